//! Designs DOB channels from JSON parameters, for comparison with scipy / numpy in the tests.
//! Reads one JSON request from stdin and writes one JSON answer to stdout:
//! request `{"channels": [{"plant": {"joint": {"inertia", "viscous", "torque_constant",
//! "gear_ratio"}} | {"continuous": {"num": [..], "den": [..]}}, "sample_time",
//! "cancelation_radius", "q_filter_order", "q_filter_cutoff_hz", "servo_bandwidth_hz",
//! "servo_damping", "observer_pole_hz", "i_max"}]}` (a missing field takes the value of
//! `ChannelParams::default()`);
//! answer `{"channels": [{"plant_num", "plant_den", "a", "b", "r", "s", "t", "closed_loop",
//! "q_f_num", "q_f_den", "q_d_num", "q_d_den", "f_y_num", "f_y_den", "f_u_num", "f_u_den"}
//! | {"error": "...", "parameter": name or null}]}` (with `plant_num`, `plant_den` also
//! beside an error when only a later design stage refused the channel). Every polynomial
//! is the list of its `z^-1` coefficients as the crate stores them (`c[k]` multiplies
//! `z^-k`).

use dob::channel::{ChannelDesign, ChannelParams, NominalPlant};
use dob::poly::{Poly, TransferFunction};
use dob::zoh::zoh;
use serde::Deserialize;
use serde_json::{json, Value};
use std::process::ExitCode;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    plant: Option<NominalPlant>,
    sample_time: Option<f64>,
    cancelation_radius: Option<f64>,
    q_filter_order: Option<usize>,
    q_filter_cutoff_hz: Option<f64>,
    servo_bandwidth_hz: Option<f64>,
    servo_damping: Option<f64>,
    observer_pole_hz: Option<f64>,
    i_max: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Request {
    channels: Vec<Params>,
}

impl Params {
    fn channel_params(self) -> ChannelParams {
        let d = ChannelParams::default();
        ChannelParams {
            plant: self.plant.unwrap_or(d.plant),
            sample_time: self.sample_time.unwrap_or(d.sample_time),
            cancelation_radius: self.cancelation_radius.unwrap_or(d.cancelation_radius),
            q_filter_order: self.q_filter_order.unwrap_or(d.q_filter_order),
            q_filter_cutoff_hz: self.q_filter_cutoff_hz.unwrap_or(d.q_filter_cutoff_hz),
            servo_bandwidth_hz: self.servo_bandwidth_hz.unwrap_or(d.servo_bandwidth_hz),
            servo_damping: self.servo_damping.unwrap_or(d.servo_damping),
            observer_pole_hz: self.observer_pole_hz.unwrap_or(d.observer_pole_hz),
            i_max: self.i_max.unwrap_or(d.i_max),
        }
    }
}

fn coeffs(p: &Poly) -> Value {
    json!(p.coeffs)
}

fn tf(name: &str, t: &TransferFunction, out: &mut serde_json::Map<String, Value>) {
    out.insert(format!("{name}_num"), coeffs(&t.num));
    out.insert(format!("{name}_den"), coeffs(&t.den));
}

fn answer(params: ChannelParams) -> Value {
    // The ZOH model on its own, so that it can be compared even where the rest of the
    // design refuses the plant.
    let mut out = serde_json::Map::new();
    if let Ok(plant) = params
        .plant
        .continuous()
        .and_then(|tf| zoh(&tf, params.sample_time))
    {
        out.insert("plant_num".into(), coeffs(&plant.num));
        out.insert("plant_den".into(), coeffs(&plant.den));
    }
    match ChannelDesign::new(params) {
        Err(e) => {
            out.insert("error".into(), json!(e.to_string()));
            out.insert("parameter".into(), json!(e.parameter()));
            Value::Object(out)
        }
        Ok(d) => {
            out.insert("a".into(), coeffs(d.a()));
            out.insert("b".into(), coeffs(d.b()));
            out.insert("r".into(), coeffs(d.r()));
            out.insert("s".into(), coeffs(d.s()));
            out.insert("t".into(), coeffs(d.t()));
            out.insert("closed_loop".into(), coeffs(d.closed_loop()));
            tf("q_f", &d.q_f().tf, &mut out);
            tf("q_d", d.q_d(), &mut out);
            tf("f_y", d.f_y(), &mut out);
            tf("f_u", d.f_u(), &mut out);
            Value::Object(out)
        }
    }
}

fn run() -> Result<(), String> {
    let request: Request = probes::read_request()?;
    let channels: Vec<Value> = request
        .channels
        .into_iter()
        .map(|p| answer(p.channel_params()))
        .collect();
    println!("{}", json!({ "channels": channels }));
    Ok(())
}

fn main() -> ExitCode {
    probes::exit("dob_probe", run())
}
