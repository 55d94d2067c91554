//! One FMU instance: the state machine and the checks of the standard around a model, in
//! safe Rust. The C entry points in `ffi` only turn pointers into slices and call these.

use crate::describe;
use crate::logger::{Log, Logger};
use crate::model::{Data, Environment, Initialize, Model, Step, StepError};
use crate::restore::{self, Phase};
use crate::snapshot::{self, BuiltFrom, Core, Snapshot};
use crate::state::{Fmi2, Function, Standard, State};
use crate::types::{self, Status};
use crate::variables::{accepts, ScalarValue, Variable, Variables};
use std::ffi::{c_int, CString};
use std::marker::PhantomData;
use std::sync::Arc;

/// Why a call was refused.
pub enum Refusal {
    /// Not allowed now (wrong state, or a capability the FMU does not have): `fmi2Error`,
    /// and nothing changes, not even the state machine's state.
    Refused(String),
    /// Bad arguments or a failure of the model: `fmi2Error`, the model data stay as they were
    /// and the instance enters the standard's error state, from which `fmi2SetFMUstate` or
    /// `fmi2Reset` recover.
    Error(String),
    /// The request cannot be answered, the instance continues: `fmi2Discard`.
    Discard(String),
}

pub type Outcome<T = ()> = Result<T, Refusal>;

/// Two communication points are the same if they differ by less than this fraction of the
/// step, plus a few units in the last place of the time itself: masters that accumulate
/// time and masters that compute `t0 + n h` then both agree with the FMU, while a point
/// even a small fraction of a step off is refused at any time scale.
const TIME_MATCH_STEP_FRACTION: f64 = 1e-3;
const TIME_MATCH_ULPS: f64 = 16.0;

/// A step no longer than this fraction of the model's communication step (its
/// `DefaultExperiment` step size) is rounding, not time: a master that accumulates its time
/// reaches the stop time with a last step of that size (OMSimulator: from
/// t = 9.999999999999897 by 1.03e-13 s to 10 after 1 ms steps), and a model asked to advance
/// by it works for nothing (the plant and the controller moved their outputs on it) or
/// refuses it (joint_dob: no whole number of samples). The layer completes such a step
/// without the model: the FMU's time becomes the master's t + h and nothing else changes.
/// The fraction is far above the rounding of any realistic run (about 1e-10 after 1e4
/// steps) and far below any step a master means (at 1e-9 of a 1 ms step, 1 ps).
pub const ROUNDING_STEP_FRACTION: f64 = 1e-9;

/// The most values one `fmi2Get*` or `fmi2Set*` call may ask for. The standard sets no
/// bound (a value reference may repeat), but the layer copies the values of a call into
/// buffers of `nvr` elements (Booleans and Strings differ from their C form), so an absurd
/// count would make it allocate for arrays the master cannot have, and a failed allocation
/// aborts the whole process instead of refusing the call. 2^20 is thousands of times the
/// variable count of any of the project's models (a few hundred at most) and keeps those
/// buffers to a few tens of MB.
pub const MAX_VALUES_PER_CALL: usize = 1 << 20;

/// The first check of every `fmi2Get*` and `fmi2Set*` call, made before its arrays are read
/// or anything is allocated for its values.
pub fn check_value_count(nvr: usize) -> Outcome {
    check_count(nvr, "nvr")
}

/// [`check_value_count`] of the count passed as the argument `name` (FMI 3.0 has two,
/// nValueReferences and nValues).
pub fn check_count(n: usize, name: &str) -> Outcome {
    if n > MAX_VALUES_PER_CALL {
        return Err(Refusal::Error(format!(
            "{name} = {n} is above the limit of {MAX_VALUES_PER_CALL} values per call"
        )));
    }
    Ok(())
}

/// What an initialised instance runs with besides its data: the Built part, the workspace
/// made for it, and the copy of the State and Outputs that a failed step is undone with.
struct Running<M: Model> {
    built: Arc<BuiltFrom<M>>,
    workspace: M::Workspace,
    /// Refreshed with `clone_from` before each step, so that it reuses its allocations.
    undo: Option<(M::State, M::Outputs)>,
}

/// An instance of model `M` behind the C API of standard `S`.
pub struct Instance<M: Model, S: Standard = Fmi2> {
    table: Variables<Data<M>>,
    /// The value references of the Real outputs, which every step checks for finiteness:
    /// found once, so that the check does not walk the whole table at every step.
    real_outputs: Vec<usize>,
    guid: String,
    logger: Logger,
    logging_at_instantiate: Vec<bool>,
    env: Environment,
    core: Core<Data<M>>,
    pristine: Core<Data<M>>,
    running: Option<Running<M>>,
    /// The Built part made last (in initialization mode, or for a restored state), kept so
    /// that equal parameters are not built again.
    recent: Option<Arc<BuiltFrom<M>>>,
    /// Set by `fmi2Set*` in initialization mode: outputs must be recalculated before a get.
    outputs_stale: bool,
    /// The FMU states this instance handed out, owned here so that a pointer that is not
    /// one of them is refused instead of dereferenced, and none leaks on `fmi2FreeInstance`.
    snapshots: Vec<*mut Snapshot<M>>,
    /// Keeps the strings returned by `fmi2GetString` alive until the next call.
    strings: Vec<CString>,
    standard: PhantomData<fn() -> S>,
}

impl<M: Model, S: Standard> Drop for Instance<M, S> {
    fn drop(&mut self) {
        for p in self.snapshots.drain(..) {
            // SAFETY: every pointer in `snapshots` came from Box::into_raw in this instance
            // and is removed from the list when freed, so each is freed exactly once.
            drop(unsafe { Box::from_raw(p) });
        }
    }
}

/// Whether `a` and `b` are the same communication point for a step of `step`; `rounding` is
/// the size of a rounding-sized step, so that the point of such a step is not held to a
/// tighter standard than the step itself.
fn time_matches(a: f64, b: f64, step: f64, rounding: f64) -> bool {
    let ulps = TIME_MATCH_ULPS * f64::EPSILON * a.abs().max(b.abs()).max(1.0);
    (a - b).abs() <= TIME_MATCH_STEP_FRACTION * step + rounding + ulps
}

/// The largest step the layer completes without the model (see `ROUNDING_STEP_FRACTION`).
fn rounding_step<M: Model>() -> f64 {
    ROUNDING_STEP_FRACTION * M::info().default_experiment.step_size
}

impl<M: Model, S: Standard> Instance<M, S> {
    /// `fmi2Instantiate` after the C strings were decoded. `expected_guid` is checked before
    /// the model is built.
    pub fn new(
        logger: Logger,
        fmu_type: c_int,
        expected_guid: &str,
        env: &Environment,
    ) -> Result<Self, String> {
        if fmu_type != types::CO_SIMULATION {
            return Err(format!(
                "fmuType = {fmu_type}: this FMU implements only Co-Simulation (fmi2CoSimulation = 1)"
            ));
        }
        let table = describe::table::<M>().map_err(|e| format!("invalid variable table: {e}"))?;
        let guid = describe::describe(&table, None).guid;
        if expected_guid != guid {
            return Err(format!(
                "{} {expected_guid} does not match this binary's {guid}: the modelDescription.xml belongs to another build",
                S::TOKEN
            ));
        }
        let real_outputs = table
            .iter()
            .enumerate()
            .filter(|(_, v)| {
                v.causality == crate::variables::Causality::Output
                    && matches!(v.binding, crate::variables::Binding::Real { .. })
            })
            .map(|(vr, _)| vr)
            .collect();
        let core = Core {
            state: State::Instantiated,
            time: 0.0,
            stop_time: None,
            last_successful_time: 0.0,
            data: Data::at_start(env)?,
        };
        Ok(Self {
            table,
            real_outputs,
            guid,
            logging_at_instantiate: logger.enabled().to_vec(),
            logger,
            env: env.clone(),
            pristine: core.clone(),
            core,
            running: None,
            recent: None,
            outputs_stale: false,
            snapshots: Vec::new(),
            strings: Vec::new(),
            standard: PhantomData,
        })
    }

    pub fn logger(&self) -> &Logger {
        &self.logger
    }

    pub fn state(&self) -> State {
        self.core.state
    }

    pub fn time(&self) -> f64 {
        self.core.time
    }

    /// FMI's last successful time: the end of the last completed step.
    pub fn last_successful_time(&self) -> f64 {
        self.core.last_successful_time
    }

    /// The variable table the instance serves, value reference = index.
    pub fn table(&self) -> &Variables<Data<M>> {
        &self.table
    }

    /// Turns an outcome into the status returned to the master, logging the reason and
    /// moving to the error state where the standard says so.
    pub fn finish(&mut self, function: Function, outcome: Outcome<Status>) -> Status {
        match outcome {
            Ok(status) => status,
            Err(Refusal::Refused(message)) => {
                self.logger.log(
                    Status::Error,
                    "logStatusError",
                    &format!("{}: {message}", S::c_name(function)),
                );
                if S::REFUSAL_ENTERS_ERROR && self.core.state != State::Fatal {
                    self.core.state = State::Error;
                }
                Status::Error
            }
            Err(Refusal::Error(message)) => {
                self.logger.log(
                    Status::Error,
                    "logStatusError",
                    &format!("{}: {message}", S::c_name(function)),
                );
                if self.core.state != State::Fatal {
                    self.core.state = State::Error;
                }
                Status::Error
            }
            Err(Refusal::Discard(message)) => {
                self.logger.log(
                    Status::Discard,
                    "logStatusDiscard",
                    &format!("{}: {message}", S::c_name(function)),
                );
                Status::Discard
            }
        }
    }

    /// A panic inside an entry point: the instance is unusable from now on.
    pub fn enter_fatal(&mut self, function: Function, what: &str) {
        self.core.state = State::Fatal;
        self.logger.log(
            Status::Fatal,
            "logStatusFatal",
            &format!("{}: internal error: {what}", S::c_name(function)),
        );
    }

    /// The first check of every entry point: the standard's state table.
    pub fn allowed(&self, function: Function) -> Outcome {
        if S::allowed_states(function).contains(self.core.state) {
            Ok(())
        } else {
            Err(Refusal::Refused(format!(
                "illegal call sequence: not allowed in state {}",
                S::state_name(self.core.state)
            )))
        }
    }

    pub fn set_debug_logging(&mut self, on: bool, categories: &[&str]) -> Outcome<Status> {
        self.allowed(Function::SetDebugLogging)?;
        self.logger
            .set_debug_logging(on, categories)
            .map_err(Refusal::Error)?;
        Ok(Status::Ok)
    }

    pub fn setup_experiment(
        &mut self,
        tolerance: Option<f64>,
        start_time: f64,
        stop_time: Option<f64>,
    ) -> Outcome<Status> {
        self.allowed(Function::SetupExperiment)?;
        self.check_experiment(tolerance, start_time, stop_time)?;
        self.core.time = start_time;
        self.core.last_successful_time = start_time;
        self.core.stop_time = stop_time;
        Ok(Status::Ok)
    }

    fn check_experiment(
        &self,
        tolerance: Option<f64>,
        start_time: f64,
        stop_time: Option<f64>,
    ) -> Outcome {
        if !start_time.is_finite() {
            return Err(Refusal::Error(format!(
                "startTime = {start_time} is not finite"
            )));
        }
        if let Some(tol) = tolerance {
            if !(tol.is_finite() && tol > 0.0) {
                return Err(Refusal::Error(format!(
                    "tolerance = {tol} must be positive and finite"
                )));
            }
        }
        if let Some(stop) = stop_time {
            if !(stop.is_finite() && stop >= start_time) {
                return Err(Refusal::Error(format!(
                    "stopTime = {stop} must be finite and not before startTime = {start_time}"
                )));
            }
        }
        Ok(())
    }

    pub fn enter_initialization_mode(&mut self) -> Outcome<Status> {
        self.allowed(Function::EnterInitializationMode)?;
        self.calculate_initial_outputs().map_err(Refusal::Error)?;
        self.core.state = State::InitializationMode;
        self.outputs_stale = false;
        Ok(Status::Ok)
    }

    /// FMI 3.0's `fmi3EnterInitializationMode`, which also sets up the experiment: both
    /// done, or, refused, neither.
    pub fn enter_initialization_mode_at(
        &mut self,
        tolerance: Option<f64>,
        start_time: f64,
        stop_time: Option<f64>,
    ) -> Outcome<Status> {
        self.allowed(Function::EnterInitializationMode)?;
        let before = (
            self.core.time,
            self.core.last_successful_time,
            self.core.stop_time,
        );
        self.check_experiment(tolerance, start_time, stop_time)?;
        self.core.time = start_time;
        self.core.last_successful_time = start_time;
        self.core.stop_time = stop_time;
        let entered = self.enter_initialization_mode();
        if entered.is_err() {
            (
                self.core.time,
                self.core.last_successful_time,
                self.core.stop_time,
            ) = before;
        }
        entered
    }

    /// The Built part of `parameters`: the one running or made last if their parameters
    /// are equal, else a new one.
    fn built_for(&self, parameters: &M::Parameters) -> Result<Arc<BuiltFrom<M>>, String> {
        let known = self.running.as_ref().map(|r| &r.built);
        if let Some(b) = known
            .into_iter()
            .chain(&self.recent)
            .find(|b| b.parameters == *parameters)
        {
            return Ok(b.clone());
        }
        Ok(Arc::new(BuiltFrom {
            parameters: parameters.clone(),
            built: M::build(parameters, &self.env)?,
        }))
    }

    /// The model initialised from the current parameters and inputs, not yet committed:
    /// the resolved parameters, the start State and outputs, the Built part and a workspace.
    /// A `preview` (the outputs of initialization mode) mutes the model's messages.
    #[allow(clippy::type_complexity)]
    fn initialized(
        &mut self,
        preview: bool,
    ) -> Result<(Data<M>, Arc<BuiltFrom<M>>, M::Workspace), String> {
        let mut parameters = self.core.data.parameters.clone();
        M::resolve(&mut parameters, &self.env)?;
        let built = self.built_for(&parameters)?;
        self.recent = Some(built.clone());
        let mut workspace = M::workspace(&built.built);
        let mut outputs = self.core.data.outputs.clone();
        let log = Log {
            logger: &self.logger,
            muted: preview,
        };
        let state = M::initialize(Initialize {
            start_time: self.core.time,
            parameters: &parameters,
            inputs: &self.core.data.inputs,
            outputs: &mut outputs,
            built: &built.built,
            workspace: &mut workspace,
            log: &log,
        })?;
        let data = Data {
            parameters,
            inputs: self.core.data.inputs.clone(),
            outputs,
            state: Some(state),
        };
        Ok((data, built, workspace))
    }

    /// The outputs in initialization mode: those of the model initialised from the current
    /// parameters and inputs (the parameters themselves are resolved on exit only).
    fn calculate_initial_outputs(&mut self) -> Result<(), String> {
        if let Some(result) = M::initial_outputs(
            &self.core.data.parameters,
            &self.core.data.inputs,
            &mut self.core.data.outputs,
            &self.env,
        ) {
            return result;
        }
        let (data, _, _) = self.initialized(true)?;
        self.core.data.outputs = data.outputs;
        Ok(())
    }

    pub fn exit_initialization_mode(&mut self) -> Outcome<Status> {
        self.allowed(Function::ExitInitializationMode)?;
        let (data, built, workspace) = self.initialized(false).map_err(Refusal::Error)?;
        if let Some(names) = self.non_finite_outputs(&data) {
            return Err(Refusal::Error(format!(
                "initialization would give non-finite outputs: {names}"
            )));
        }
        let undo = data
            .state
            .as_ref()
            .map(|state| (state.clone(), data.outputs.clone()));
        self.core.data = data;
        self.running = Some(Running {
            built,
            workspace,
            undo,
        });
        self.core.state = State::StepComplete;
        self.core.last_successful_time = self.core.time;
        self.outputs_stale = false;
        Ok(Status::Ok)
    }

    pub fn terminate(&mut self) -> Outcome<Status> {
        self.allowed(Function::Terminate)?;
        self.core.state = State::Terminated;
        Ok(Status::Ok)
    }

    /// Back to the instance as `fmi2Instantiate` returned it. FMU states handed out before
    /// stay valid.
    pub fn reset(&mut self) -> Outcome<Status> {
        self.allowed(Function::Reset)?;
        self.core = self.pristine.clone();
        self.running = None;
        self.logger.restore_enabled(&self.logging_at_instantiate);
        self.outputs_stale = false;
        self.strings.clear();
        Ok(Status::Ok)
    }

    fn variable<T: ScalarValue>(&self, vr: u32) -> Result<&Variable<Data<M>>, Refusal> {
        let var = self.table.get(vr).ok_or_else(|| {
            Refusal::Error(format!(
                "unknown value reference {vr} (this FMU has 0..{})",
                self.table.len().saturating_sub(1)
            ))
        })?;
        if T::access(&var.binding).is_none() {
            return Err(Refusal::Error(format!(
                "value reference {vr} is '{}', a {} variable",
                var.name,
                var.binding.type_name()
            )));
        }
        Ok(var)
    }

    /// `fmi2Get*`: every value reference is checked before any value is written.
    pub fn get<T: ScalarValue>(
        &mut self,
        function: Function,
        vrs: &[u32],
        out: &mut [T],
    ) -> Outcome<Status> {
        self.allowed(function)?;
        for &vr in vrs {
            self.variable::<T>(vr)?;
        }
        self.get_checked(vrs, out)
    }

    /// [`Self::get`] after its checks: the state allows the get, and every value reference
    /// is a `T` variable of the table (the FMI 3.0 array view checks its own references and
    /// collects their elements, which need no second check).
    pub fn get_checked<T: ScalarValue>(&mut self, vrs: &[u32], out: &mut [T]) -> Outcome<Status> {
        if self.core.state == State::InitializationMode && self.outputs_stale {
            self.calculate_initial_outputs().map_err(Refusal::Error)?;
            self.outputs_stale = false;
        }
        for (slot, &vr) in out.iter_mut().zip(vrs) {
            let access = T::access(&self.table.list[vr as usize].binding).expect("checked");
            *slot = (access.get)(&self.core.data);
        }
        Ok(Status::Ok)
    }

    /// `fmi2Get*` for String: the returned pointers stay valid until the next call.
    pub fn get_strings(&mut self, vrs: &[u32]) -> Outcome<Vec<*const std::ffi::c_char>> {
        let mut values = vec![String::new(); vrs.len()];
        self.get::<String>(Function::GetString, vrs, &mut values)?;
        self.strings = values
            .into_iter()
            .map(|s| CString::new(s.replace('\0', "?")).expect("no interior NUL after replace"))
            .collect();
        Ok(self.strings.iter().map(|s| s.as_ptr()).collect())
    }

    /// `fmi2Set*`: every value is validated before any is applied, so a refused call
    /// changes nothing.
    pub fn set<T: ScalarValue + Clone>(
        &mut self,
        function: Function,
        vrs: &[u32],
        values: &[T],
    ) -> Outcome<Status> {
        self.allowed(function)?;
        let state = self.core.state;
        for (&vr, value) in vrs.iter().zip(values) {
            let var = self.variable::<T>(vr)?;
            if !var.settable_in(state) {
                return Err(Refusal::Refused(format!(
                    "illegal call sequence: '{}' (a {} {}) cannot be set in state {}",
                    var.name,
                    var.variability.as_str(),
                    var.causality.as_str(),
                    S::state_name(state)
                )));
            }
            let access = T::access(&var.binding).expect("checked");
            accepts(access, value).map_err(|why| {
                Refusal::Error(format!("'{}' (vr {vr}) refused: {why}", var.name))
            })?;
        }
        for (&vr, value) in vrs.iter().zip(values) {
            let access = T::access(&self.table.list[vr as usize].binding).expect("checked");
            let set = access
                .set
                .as_ref()
                .expect("settable variables have setters");
            set(&mut self.core.data, value.clone());
        }
        if state == State::InitializationMode {
            self.outputs_stale = true;
        }
        Ok(Status::Ok)
    }

    pub fn do_step(&mut self, current: f64, step: f64) -> Outcome<Status> {
        self.allowed(Function::DoStep)?;
        if !(step.is_finite() && step > 0.0) {
            return Err(Refusal::Error(format!(
                "communicationStepSize = {step} must be positive and finite"
            )));
        }
        // A subnormal step has lost precision down to a single bit at 5e-324: no master means
        // it, it is an underflow or garbage, and completing it as rounding would hide that.
        // (Debug formatting here and below: plain decimals of such values run to hundreds of
        // digits.)
        if step < f64::MIN_POSITIVE {
            return Err(Refusal::Error(format!(
                "communicationStepSize = {step:?} is subnormal: below the smallest normal double, {:?}",
                f64::MIN_POSITIVE
            )));
        }
        let rounding = rounding_step::<M>();
        if !current.is_finite() || !time_matches(current, self.core.time, step, rounding) {
            return Err(Refusal::Error(format!(
                "currentCommunicationPoint = {current} is not the current time {} of the FMU",
                self.core.time
            )));
        }
        let end = current + step;
        // Completed, such a step would leave the FMU's time and fmi2LastSuccessfulTime where
        // they are while the master counts it (at t = 2^53 s the doubles are 2 s apart and a
        // step of 1 ms is lost whole), and a model stepped by it would drift from its time.
        if end == current {
            return Err(Refusal::Error(format!(
                "currentCommunicationPoint = {current:?} + communicationStepSize = {step:?} is \
                 {current:?} again: the step is too small to advance the time in double precision"
            )));
        }
        if let Some(stop) = self.core.stop_time {
            if end > stop && !time_matches(end, stop, step, rounding) {
                return Err(Refusal::Error(format!(
                    "a step to {end} passes the stop time {stop} given to {}",
                    S::c_name(S::EXPERIMENT)
                )));
            }
        }
        let log = Log {
            logger: &self.logger,
            muted: false,
        };
        if step <= rounding {
            log.info(
                "logEvents",
                &format!(
                    "a step of {step} s from {current} is rounding (at most {rounding} s): \
                     the time moves to {end}, the model is not stepped"
                ),
            );
            self.core.time = end;
            self.core.last_successful_time = end;
            return Ok(Status::Ok);
        }
        let Some(running) = self.running.as_mut() else {
            return Err(Refusal::Error("the model was not initialized".into()));
        };
        let (Some(state), Some(undo)) = (self.core.data.state.as_mut(), running.undo.as_mut())
        else {
            return Err(Refusal::Error("the model was not initialized".into()));
        };
        undo.0.clone_from(state);
        undo.1.clone_from(&self.core.data.outputs);
        let outcome = M::do_step(Step {
            time: current,
            step,
            parameters: &self.core.data.parameters,
            inputs: &self.core.data.inputs,
            state,
            outputs: &mut self.core.data.outputs,
            built: &running.built.built,
            workspace: &mut running.workspace,
            log: &log,
        });
        // The models refuse such a step themselves; this is the layer's guarantee that no
        // fmi2OK ever hands out a NaN, should one miss it.
        let outcome = match outcome {
            Ok(()) => match self.non_finite_outputs(&self.core.data) {
                Some(names) => Err(StepError::Error(format!(
                    "it gave non-finite outputs: {names}"
                ))),
                None => Ok(()),
            },
            Err(e) => Err(e),
        };
        if outcome.is_err() {
            // All or nothing: the State and the Outputs as they were before the step.
            let running = self.running.as_mut().expect("checked above");
            let undo = running.undo.as_mut().expect("checked above");
            let state = self.core.data.state.as_mut().expect("checked above");
            std::mem::swap(state, &mut undo.0);
            std::mem::swap(&mut self.core.data.outputs, &mut undo.1);
        }
        match outcome {
            Ok(()) => {
                self.core.time = end;
                self.core.last_successful_time = end;
                Ok(Status::Ok)
            }
            Err(StepError::Discard(why)) => {
                self.core.state = S::DISCARDED_STEP;
                self.core.last_successful_time = current;
                Err(Refusal::Discard(format!(
                    "step from {current} to {end} discarded: {why}"
                )))
            }
            Err(StepError::Error(why)) => Err(Refusal::Error(format!(
                "step from {current} to {end} failed: {why}"
            ))),
        }
    }

    fn owns(&self, p: *mut Snapshot<M>) -> bool {
        self.snapshots.contains(&p)
    }

    fn own_snapshot(&self, p: *mut Snapshot<M>, what: &str) -> Outcome<&Snapshot<M>> {
        if !self.owns(p) {
            return Err(Refusal::Error(format!(
                "{what} {p:?} is not an FMU state of this instance"
            )));
        }
        // SAFETY: `p` is in `snapshots`, so it is a live Box owned by this instance.
        Ok(unsafe { &*p })
    }

    /// Stores `core` in the snapshot `*slot` (reused if it is one of ours) or in a new one.
    fn store(
        &mut self,
        slot: *mut Snapshot<M>,
        core: Core<Data<M>>,
        built: Option<Arc<BuiltFrom<M>>>,
    ) -> Outcome<*mut Snapshot<M>> {
        if slot.is_null() {
            let p = Box::into_raw(Box::new(Snapshot {
                core,
                built,
                bytes: None,
            }));
            self.snapshots.push(p);
            return Ok(p);
        }
        if !self.owns(slot) {
            return Err(Refusal::Error(format!(
                "*FMUstate = {slot:?} is neither NULL nor an FMU state of this instance"
            )));
        }
        // SAFETY: `slot` is in `snapshots`, a live Box owned by this instance, and no other
        // reference to it exists during this call.
        let snapshot = unsafe { &mut *slot };
        snapshot.core = core;
        snapshot.built = built;
        snapshot.bytes = None;
        Ok(slot)
    }

    pub fn get_fmu_state(&mut self, slot: *mut Snapshot<M>) -> Outcome<*mut Snapshot<M>> {
        self.allowed(Function::GetFmuState)?;
        let built = self.running.as_ref().map(|r| r.built.clone());
        let built = built.filter(|_| self.core.data.state.is_some());
        self.store(slot, self.core.clone(), built)
    }

    pub fn set_fmu_state(&mut self, p: *mut Snapshot<M>) -> Outcome<Status> {
        self.allowed(Function::SetFmuState)?;
        let snapshot = self.own_snapshot(p, "FMUstate")?;
        let core = snapshot.core.clone();
        let built = snapshot.built.clone();
        if let Some(built) = built {
            // The workspace belongs to the Built part: a state of another is given a new one.
            let same = self
                .running
                .as_ref()
                .is_some_and(|r| Arc::ptr_eq(&r.built, &built));
            if !same {
                let workspace = M::workspace(&built.built);
                self.running = Some(Running {
                    built,
                    workspace,
                    undo: None,
                });
            }
            let running = self.running.as_mut().expect("just set");
            running.undo = core
                .data
                .state
                .as_ref()
                .map(|state| (state.clone(), core.data.outputs.clone()));
        }
        self.core = core;
        // A state saved in initialization mode may have been saved between a set and a get:
        // recalculate the outputs before the next get rather than trust them.
        self.outputs_stale = self.core.state == State::InitializationMode;
        Ok(Status::Ok)
    }

    // The pointer is compared with the instance's own list before it is dereferenced, so a
    // foreign or dangling pointer is refused, never followed.
    #[allow(clippy::not_unsafe_ptr_arg_deref)]
    pub fn free_fmu_state(&mut self, p: *mut Snapshot<M>) -> Outcome<Status> {
        self.allowed(Function::FreeFmuState)?;
        if p.is_null() {
            // The standard: freeing a NULL state does nothing.
            return Ok(Status::Ok);
        }
        self.own_snapshot(p, "FMUstate")?;
        self.snapshots.retain(|&q| q != p);
        // SAFETY: `p` was owned by this instance and has just been removed from the list,
        // so it is freed exactly once.
        drop(unsafe { Box::from_raw(p) });
        Ok(Status::Ok)
    }

    fn serialized(&mut self, p: *mut Snapshot<M>) -> Outcome<&[u8]> {
        self.own_snapshot(p, "FMUstate")?;
        // SAFETY: checked above: a live Box owned by this instance, not otherwise borrowed.
        let snapshot = unsafe { &mut *p };
        if snapshot.bytes.is_none() {
            let bytes = snapshot::encode(&self.guid, &snapshot.core).map_err(Refusal::Error)?;
            snapshot.bytes = Some(bytes);
        }
        Ok(snapshot.bytes.as_deref().expect("just set"))
    }

    pub fn serialized_size(&mut self, p: *mut Snapshot<M>) -> Outcome<usize> {
        self.allowed(Function::SerializedFmuStateSize)?;
        Ok(self.serialized(p)?.len())
    }

    pub fn serialize(&mut self, p: *mut Snapshot<M>, out: &mut [u8]) -> Outcome<Status> {
        self.allowed(Function::SerializeFmuState)?;
        let bytes = self.serialized(p)?;
        if out.len() != bytes.len() {
            return Err(Refusal::Error(format!(
                "size = {} but the state needs {} bytes (ask fmi2SerializedFMUstateSize)",
                out.len(),
                bytes.len()
            )));
        }
        out.copy_from_slice(bytes);
        Ok(Status::Ok)
    }

    pub fn deserialize(
        &mut self,
        bytes: &[u8],
        slot: *mut Snapshot<M>,
    ) -> Outcome<*mut Snapshot<M>> {
        self.allowed(Function::DeSerializeFmuState)?;
        let refused = |e: String| Refusal::Error(format!("refused {} bytes: {e}", bytes.len()));
        let core: Core<Data<M>> = snapshot::decode(&self.guid, S::TOKEN, bytes).map_err(refused)?;
        restore::check_core(&core).map_err(refused)?;
        if !S::reachable(core.state) {
            return Err(refused(format!(
                "an instance of this standard is never in state {}",
                S::state_name(core.state)
            )));
        }
        restore::check_finite(&core.data, M::MAY_BE_INFINITE).map_err(refused)?;
        M::check_shape(&core.data).map_err(refused)?;
        self.check_settable_values(&core.data).map_err(refused)?;
        let inconsistent =
            |e: String| Refusal::Error(format!("the restored state is inconsistent: {e}"));
        Phase::of(core.state)
            .check_initialised(core.data.state.is_some(), "state")
            .map_err(inconsistent)?;
        let built = match &core.data.state {
            Some(state) => {
                self.check_resolved(&core.data.parameters)
                    .map_err(inconsistent)?;
                let built = self
                    .built_for(&core.data.parameters)
                    .map_err(inconsistent)?;
                M::check_restored(&core.data, state, &built.built).map_err(inconsistent)?;
                self.recent = Some(built.clone());
                Some(built)
            }
            None => None,
        };
        self.store(slot, core, built)
    }

    /// That the parameters of an initialised state are resolved: initialisation resolved
    /// them ([`Model::resolve`]), and resolving them again changes nothing.
    fn check_resolved(&self, parameters: &M::Parameters) -> Result<(), String> {
        let mut resolved = parameters.clone();
        M::resolve(&mut resolved, &self.env)?;
        if resolved == *parameters {
            return Ok(());
        }
        let given = Data::<M> {
            parameters: parameters.clone(),
            inputs: self.core.data.inputs.clone(),
            outputs: self.core.data.outputs.clone(),
            state: None,
        };
        let derived = Data::<M> {
            parameters: resolved,
            ..given.clone()
        };
        let differs = self
            .table
            .iter()
            .filter(|v| v.causality == crate::variables::Causality::Parameter)
            .find(|v| v.binding.text_of(&given) != v.binding.text_of(&derived));
        Err(match differs {
            Some(v) => format!(
                "parameter '{}' = {} is not what initialisation makes of the parameters, {}",
                v.name,
                v.binding.text_of(&given),
                v.binding.text_of(&derived)
            ),
            None => "the parameters are not what initialisation makes of them".into(),
        })
    }

    /// The Real outputs that are NaN or infinite, named (the first few), or `None`. Finding
    /// none allocates nothing, so it may run at every step.
    fn non_finite_outputs(&self, model: &Data<M>) -> Option<String> {
        use crate::variables::Binding;
        const SHOWN: usize = 8;
        let mut bad = self.real_outputs.iter().map(|&vr| &self.table.list[vr]).filter(|v| {
            matches!(&v.binding, Binding::Real { access, .. } if !(access.get)(model).is_finite())
        });
        let first = bad.next()?;
        let mut names = vec![first.name.as_str()];
        let mut more = 0;
        for v in bad {
            if names.len() < SHOWN {
                names.push(&v.name);
            } else {
                more += 1;
            }
        }
        let mut text = names.join(", ");
        if more > 0 {
            text.push_str(&format!(" and {more} more"));
        }
        Some(text)
    }

    /// Every parameter and input of `model` within its declared range and accepted by its
    /// check: restored bytes must describe a state that the setters could have produced.
    fn check_settable_values(&self, model: &Data<M>) -> Result<(), String> {
        use crate::variables::Binding;
        for v in self.table.iter() {
            let result = match &v.binding {
                Binding::Real { access, .. } if access.set.is_some() => {
                    accepts(access, &(access.get)(model))
                }
                Binding::Integer(a) if a.set.is_some() => accepts(a, &(a.get)(model)),
                Binding::Boolean(a) if a.set.is_some() => accepts(a, &(a.get)(model)),
                Binding::String(a) if a.set.is_some() => accepts(a, &(a.get)(model)),
                _ => Ok(()),
            };
            result.map_err(|why| format!("'{}' in the state: {why}", v.name))?;
        }
        Ok(())
    }

    /// For the functions whose capability flag is false.
    pub fn unsupported(&self, function: Function, capability: &str) -> Outcome<Status> {
        self.allowed(function)?;
        Err(Refusal::Refused(format!(
            "not supported: the modelDescription declares {capability}"
        )))
    }

    pub fn status(&self, function: Function, kind: c_int) -> Outcome<Status> {
        self.allowed(function)?;
        Err(Refusal::Discard(format!(
            "status kind {kind} is not available: this FMU does not run steps asynchronously"
        )))
    }

    pub fn real_status(&self, kind: c_int) -> Outcome<f64> {
        self.allowed(Function::GetRealStatus)?;
        if kind == types::LAST_SUCCESSFUL_TIME {
            Ok(self.core.last_successful_time)
        } else {
            Err(Refusal::Discard(format!(
                "status kind {kind} has no Real value (only fmi2LastSuccessfulTime)"
            )))
        }
    }

    pub fn boolean_status(&self, kind: c_int) -> Outcome<bool> {
        self.allowed(Function::GetBooleanStatus)?;
        if kind == types::TERMINATED {
            // The models never ask the master to end the simulation early.
            Ok(false)
        } else {
            Err(Refusal::Discard(format!(
                "status kind {kind} has no Boolean value (only fmi2Terminated)"
            )))
        }
    }

    pub fn guid(&self) -> &str {
        &self.guid
    }

    /// The model's data: parameters, inputs, outputs, state.
    pub fn data(&self) -> &Data<M> {
        &self.core.data
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{DefaultExperiment, ModelInfo, Start};
    use serde::{Deserialize, Serialize};

    /// Counts the steps it is given and adds up their sizes.
    struct Counter;

    #[derive(Clone, Serialize, Deserialize)]
    struct Count {
        steps: i32,
        elapsed: f64,
    }

    const STEP: f64 = 1e-3;

    impl Model for Counter {
        type Parameters = ();
        type Inputs = ();
        type Outputs = Count;
        type State = ();
        type Built = ();
        type Workspace = ();

        fn info() -> ModelInfo {
            ModelInfo {
                model_identifier: "counter",
                description: "counts its steps",
                version: "0",
                default_experiment: DefaultExperiment::fixed_step(10.0, STEP),
                log_categories: &[],
            }
        }
        fn declare(v: &mut Variables<Data<Self>>) {
            v.integer("steps", |m: &Data<Self>| m.outputs.steps)
                .output()
                .depends_on(&[])
                .initially_depends_on::<&str>(&[])
                .description("steps the model was given");
        }
        fn start(_env: &Environment) -> Result<Start<Self>, String> {
            Ok(Start {
                parameters: (),
                inputs: (),
                outputs: Count {
                    steps: 0,
                    elapsed: 0.0,
                },
            })
        }
        fn build(_: &(), _env: &Environment) -> Result<(), String> {
            Ok(())
        }
        fn workspace(_: &()) {}
        fn initialize(_: Initialize<'_, Self>) -> Result<(), String> {
            Ok(())
        }
        fn do_step(s: Step<'_, Self>) -> Result<(), StepError> {
            s.outputs.steps += 1;
            s.outputs.elapsed += s.step;
            Ok(())
        }
    }

    fn initialized(stop: Option<f64>) -> Instance<Counter> {
        started_at(0.0, stop)
    }

    fn started_at(start: f64, stop: Option<f64>) -> Instance<Counter> {
        let logger = Logger::new(None, std::ptr::null_mut(), "counter", &[], false);
        let guid = describe::guid::<Counter>().unwrap();
        let env = Environment::default();
        let mut i = Instance::<Counter>::new(logger, types::CO_SIMULATION, &guid, &env).unwrap();
        assert!(i.setup_experiment(None, start, stop).is_ok());
        assert!(i.enter_initialization_mode().is_ok());
        assert!(i.exit_initialization_mode().is_ok());
        i
    }

    fn ok(outcome: Outcome<Status>, what: &str) {
        match outcome {
            Ok(Status::Ok) => {}
            Ok(s) => panic!("{what}: status {s:?}"),
            Err(Refusal::Refused(m) | Refusal::Error(m) | Refusal::Discard(m)) => {
                panic!("{what}: refused: {m}")
            }
        }
    }

    #[test]
    fn the_last_step_of_an_accumulating_master_is_rounding() {
        // A master that adds 1 ms to its time 10^4 times is not at 10 s: IEEE 754 addition
        // gives 9.999999999999897 (the time from which OMSimulator 3.0 sends its last step
        // of 1.03e-13 s). The test needs that rounding to mean anything.
        let mut t = 0.0_f64;
        let mut i = initialized(Some(10.0));
        for n in 0..10_000 {
            ok(i.do_step(t, STEP), &format!("step {n} from {t}"));
            t += STEP;
        }
        assert_eq!(t, 9.999999999999897);
        let h = 10.0 - t;
        assert!(h > 0.0 && h < 1.1e-13, "{h}");
        let before = i.data().outputs.clone();
        ok(i.do_step(t, h), "the rounding step to the stop time");
        assert_eq!(i.time(), t + h, "the FMU's time is the master's t + h");
        assert_eq!(i.time(), 10.0);
        assert_eq!(
            i.data().outputs.steps,
            before.steps,
            "the model was stepped"
        );
        assert_eq!(i.data().outputs.elapsed.to_bits(), before.elapsed.to_bits());
        assert_eq!(i.data().outputs.steps, 10_000);
        // The stop time is reached: a real step further is refused.
        assert!(matches!(i.do_step(10.0, STEP), Err(Refusal::Error(_))));
    }

    #[test]
    fn steps_a_little_longer_than_the_nominal_one_are_steps() {
        let mut i = initialized(None);
        let h = STEP * (1.0 + 1e-10);
        let mut t = 0.0;
        for n in 0..1000 {
            ok(i.do_step(t, h), &format!("step {n} from {t}"));
            t += h;
        }
        assert_eq!(i.data().outputs.steps, 1000);
        assert_eq!(i.time(), t);
    }

    #[test]
    fn the_rounding_threshold_is_a_fraction_of_the_models_step() {
        let threshold = ROUNDING_STEP_FRACTION * STEP;
        let mut i = initialized(None);
        ok(i.do_step(0.0, threshold), "a step of the threshold");
        assert_eq!(i.data().outputs.steps, 0);
        assert_eq!(i.time(), threshold);
        // Ten times the threshold is a step the master means (10 ps after 1 ms steps).
        let t = i.time();
        ok(i.do_step(t, 10.0 * threshold), "a step above the threshold");
        assert_eq!(i.data().outputs.steps, 1);
        assert_eq!(i.data().outputs.elapsed, 10.0 * threshold);
        // A rounding step still needs the right communication point.
        let t = i.time();
        assert!(matches!(
            i.do_step(t + STEP, threshold),
            Err(Refusal::Error(m)) if m.contains("currentCommunicationPoint")
        ));
    }

    /// The refusal's message, or a panic naming what came instead.
    fn error(outcome: Outcome<Status>, what: &str) -> String {
        match outcome {
            Err(Refusal::Error(m)) => m,
            Ok(s) => panic!("{what}: accepted with status {s:?}"),
            Err(Refusal::Refused(m) | Refusal::Discard(m)) => panic!("{what}: wrong refusal: {m}"),
        }
    }

    #[test]
    fn a_step_that_cannot_move_the_time_is_refused() {
        // At 2^53 s the doubles are 2 s apart: t + 1 ms is t again.
        let t = 2.0_f64.powi(53);
        assert_eq!(t + STEP, t);
        let mut i = started_at(t, None);
        let m = error(i.do_step(t, STEP), "a step of 1 ms at 2^53 s");
        assert!(
            m.contains("currentCommunicationPoint = 9007199254740992.0")
                && m.contains("communicationStepSize = 0.001"),
            "{m}"
        );
        assert_eq!(i.data().outputs.steps, 0, "the model was stepped");
        assert_eq!((i.time(), i.core.last_successful_time), (t, t));
        // A step the doubles can hold there is an ordinary step.
        ok(i.do_step(t, 2.0), "a step of 2 s at 2^53 s");
        assert_eq!((i.data().outputs.steps, i.time()), (1, t + 2.0));

        // A rounding-sized step is refused too where it cannot move the time (half the
        // spacing of the doubles at 1 s is 1.1e-16 s), and completed where it can.
        let mut i = started_at(1.0, None);
        let m = error(i.do_step(1.0, 1e-17), "a step of 1e-17 s at 1 s");
        assert!(m.contains("1e-17") && m.contains("= 1.0"), "{m}");
        assert_eq!(i.time(), 1.0);
        ok(i.do_step(1.0, 2.3e-16), "a step of 2.3e-16 s at 1 s");
        assert_eq!((i.data().outputs.steps, i.time()), (0, 1.0 + f64::EPSILON));
    }

    #[test]
    fn a_subnormal_step_is_refused() {
        let mut i = initialized(None);
        for h in [5e-324, 1e-310, f64::MIN_POSITIVE * (1.0 - f64::EPSILON)] {
            // At t = 0 even these steps would move the time: refused for their size alone.
            assert_ne!(0.0 + h, 0.0);
            let m = error(i.do_step(0.0, h), &format!("a step of {h:?} s"));
            assert!(
                m.contains(&format!("communicationStepSize = {h:?}"))
                    && m.contains("2.2250738585072014e-308"),
                "{m}"
            );
            assert_eq!(i.time(), 0.0);
        }
        ok(
            i.do_step(0.0, f64::MIN_POSITIVE),
            "a step of the smallest normal double",
        );
        assert_eq!((i.data().outputs.steps, i.time()), (0, f64::MIN_POSITIVE));
    }

    #[test]
    fn a_call_for_more_values_than_the_limit_is_refused() {
        assert!(check_value_count(0).is_ok());
        assert!(check_value_count(MAX_VALUES_PER_CALL).is_ok());
        for nvr in [MAX_VALUES_PER_CALL + 1, 1 << 36, usize::MAX] {
            let m = error(check_value_count(nvr).map(|()| Status::Ok), "a huge nvr");
            assert!(
                m.contains(&format!("nvr = {nvr}")) && m.contains("1048576"),
                "{m}"
            );
        }
    }

    /// Puts out `1 / divisor`: a model that forgets to check its outputs.
    struct Reciprocal;

    impl Model for Reciprocal {
        type Parameters = ();
        type Inputs = f64;
        type Outputs = f64;
        type State = ();
        type Built = ();
        type Workspace = ();

        fn info() -> ModelInfo {
            ModelInfo {
                model_identifier: "reciprocal",
                description: "y = 1 / divisor",
                version: "0",
                default_experiment: DefaultExperiment::fixed_step(1.0, STEP),
                log_categories: &[],
            }
        }
        fn declare(v: &mut Variables<Data<Self>>) {
            v.real("divisor", |m: &Data<Self>| m.inputs)
                .input(|m: &mut Data<Self>, x| m.inputs = x)
                .description("divides one");
            v.real("y", |m: &Data<Self>| m.outputs)
                .output()
                .depends_on(&[])
                .initially_depends_on(&["divisor"])
                .description("1 / divisor");
        }
        fn start(_env: &Environment) -> Result<Start<Self>, String> {
            Ok(Start {
                parameters: (),
                inputs: 1.0,
                outputs: 1.0,
            })
        }
        fn build(_: &(), _env: &Environment) -> Result<(), String> {
            Ok(())
        }
        fn workspace(_: &()) {}
        fn initialize(init: Initialize<'_, Self>) -> Result<(), String> {
            *init.outputs = 1.0 / *init.inputs;
            Ok(())
        }
        fn do_step(s: Step<'_, Self>) -> Result<(), StepError> {
            *s.outputs = 1.0 / *s.inputs;
            Ok(())
        }
    }

    fn reciprocal(divisor: f64) -> Instance<Reciprocal> {
        let logger = Logger::new(None, std::ptr::null_mut(), "reciprocal", &[], false);
        let guid = describe::guid::<Reciprocal>().unwrap();
        let mut i = Instance::<Reciprocal>::new(
            logger,
            types::CO_SIMULATION,
            &guid,
            &Environment::default(),
        )
        .unwrap();
        ok(i.setup_experiment(None, 0.0, None), "setup");
        ok(i.enter_initialization_mode(), "enter");
        ok(i.set(Function::SetReal, &[0], &[divisor]), "divisor");
        i
    }

    #[test]
    fn no_call_returns_ok_with_a_non_finite_output() {
        // At initialization: refused, the model as it was.
        let mut i = reciprocal(0.0);
        let m = error(i.exit_initialization_mode(), "exit with y = inf");
        assert!(m.contains("non-finite outputs: y"), "{m}");
        assert_eq!(i.data().outputs, 1.0, "the model was left as it was");

        // At a step: an error, and the time stays.
        let mut i = reciprocal(2.0);
        ok(i.exit_initialization_mode(), "exit");
        ok(i.do_step(0.0, STEP), "a finite step");
        ok(i.set(Function::SetReal, &[0], &[0.0]), "divisor 0");
        let m = error(i.do_step(STEP, STEP), "a step to y = inf");
        assert!(m.contains("non-finite outputs: y"), "{m}");
        assert_eq!(i.time(), STEP);
    }
}
