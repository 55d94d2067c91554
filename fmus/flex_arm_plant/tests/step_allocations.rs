//! A step of the plant allocates nothing: `fmi2DoStep` (the layer's instance and the model's
//! `do_step`, after initialization) is counted by a counting global allocator, on both
//! shipped arms, compliant and rigid joints, on the KKT path. The null-space path is left
//! out: its SVD allocates (it is the fallback for rank-deficient Jacobians only).

use flex_arm_plant::FlexArmPlant;
use fmi2::{Environment, Function, Instance, Logger, Outcome, Refusal};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

thread_local! {
    // Per thread, so that the test harness's own threads do not count.
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

/// The system allocator, counting the allocations (and reallocations) of each thread.
struct Counting;

// SAFETY: every call is forwarded unchanged to the system allocator; counting touches only
// a const-initialised thread-local cell without destructor, which does not allocate.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.with(|c| c.set(c.get() + 1));
        // SAFETY: forwarded contract.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded contract.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.with(|c| c.set(c.get() + 1));
        // SAFETY: forwarded contract.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static COUNTING: Counting = Counting;

fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

/// The value of an accepted call; the message of a refused one.
fn ok<T>(outcome: Outcome<T>) -> T {
    match outcome {
        Ok(value) => value,
        Err(Refusal::Refused(why) | Refusal::Error(why) | Refusal::Discard(why)) => panic!("{why}"),
    }
}

fn resources() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../arm")
}

/// An initialized plant with the given parameters.
fn plant(arm: &str, solver: &str, rigid_joints: bool) -> Instance<FlexArmPlant> {
    let env = Environment {
        instance_name: "allocations".into(),
        resource_dir: Some(resources()),
    };
    let logger = Logger::new(None, std::ptr::null_mut(), "allocations", &[], false);
    let guid = fmi2::guid::<FlexArmPlant>().unwrap();
    let mut inst = Instance::<FlexArmPlant>::new(logger, 1, &guid, &env).unwrap();
    let table = fmi2::table::<FlexArmPlant>().unwrap();
    let vr = |name: &str| table.by_name(name).unwrap().0;
    ok(inst.set(
        Function::SetString,
        &[vr("arm"), vr("solver")],
        &[arm.to_string(), solver.to_string()],
    ));
    ok(inst.set(Function::SetBoolean, &[vr("rigid_joints")], &[rigid_joints]));
    ok(inst.set(
        Function::SetReal,
        &[vr("dq0[1]"), vr("dq0[4]"), vr("q0[2]")],
        &[0.05, -0.05, 0.3],
    ));
    ok(inst.setup_experiment(None, 0.0, None));
    ok(inst.enter_initialization_mode());
    ok(inst.exit_initialization_mode());
    inst
}

#[test]
fn a_step_allocates_nothing() {
    let table = fmi2::table::<FlexArmPlant>().unwrap();
    let i_cmd2 = table.by_name("i_cmd[2]").unwrap().0;
    let f_ee3 = table.by_name("F_ee[3]").unwrap().0;
    for arm in ["orbit9", "lab9"] {
        for (solver, rigid_joints) in [("kkt", false), ("auto", false), ("kkt", true)] {
            let mut inst = plant(arm, solver, rigid_joints);
            let h = 1e-3;
            let mut t = 0.0;
            let mut counted = 0;
            for step in 0..20 {
                if step % 5 == 0 {
                    // Changed inputs invalidate the integrator's first stage: that path too.
                    let value = 0.1 * step as f64;
                    ok(inst.set(Function::SetReal, &[i_cmd2, f_ee3], &[value, -value]));
                }
                let before = allocations();
                ok(inst.do_step(t, h));
                counted += allocations() - before;
                t += h;
            }
            assert_eq!(
                counted, 0,
                "{arm}, solver {solver}, rigid_joints {rigid_joints}: 20 steps allocated {counted} times"
            );
            let violation = table.by_name("constraint_violation").unwrap().0;
            let mut value = [f64::NAN];
            ok(inst.get(Function::GetReal, &[violation], &mut value));
            assert!(value[0] < 1e-9, "{arm}: constraint violation {}", value[0]);
        }
    }
}

#[test]
fn the_counter_sees_allocations() {
    let before = allocations();
    let v = std::hint::black_box(vec![1.0f64; 10]);
    assert_eq!(allocations() - before, 1);
    drop(v);
}
