//! Physical bounds shared by the FMUs' declared ranges (`min`/`max` in their
//! modelDescriptions), where the same quantity crosses from one FMU to another: a value
//! beyond them is refused as absurd, not as unusual, so each is generous for the shipped
//! arms (lab9, orbit9) and for arms read from a file.

/// The largest joint angle, rad, of a start pose or a measured or reference angle: about
/// 1600 turns, for continuously turning joints over long runs; at 1e4 rad a double still
/// resolves 2e-12 rad, so the trigonometry of a pose keeps its accuracy.
pub const MAX_JOINT_ANGLE: f64 = 1e4;

/// The largest measured or reference joint rate, rad/s: a hundred times the fastest start
/// rate the plant accepts (100 rad/s), beyond what any motor turns behind a gear.
pub const MAX_JOINT_RATE: f64 = 1e4;

/// The largest position component, m: beyond the radius of the geostationary orbit (42,164
/// km), should positions be given in an Earth-centred frame.
pub const MAX_POSITION: f64 = 1e8;

/// The largest speed component, m/s: above the orbital speed (7.8 km/s), as for the
/// plant's initial base speed.
pub const MAX_SPEED: f64 = 1e4;

/// The largest current, A, a command or a drive limit may be: the shipped drives give 3 to
/// 6 A and the largest servo amplifiers of robot joints some hundreds.
pub const MAX_CURRENT: f64 = 1e3;

/// The largest joint torque, N m, a feed-forward may ask: the strongest shipped drive gives
/// 1.5 kN m (orbit9's N K_t i_max), a hundred times that covers any arm joint.
pub const MAX_JOINT_TORQUE: f64 = 1e5;

/// The largest payload mass, kg: the heaviest a space arm has handled is about 116 t
/// (Canadarm2 berthing a cargo ship or a station module).
pub const MAX_PAYLOAD_MASS: f64 = 1.2e5;
