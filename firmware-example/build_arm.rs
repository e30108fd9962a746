//! Reads the arm's configuration file and writes it as Rust (`arm.rs` in OUT_DIR) for
//! `board::ARM`. Included by build.rs.

use serde::Deserialize;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    geometry: Geometry,
    parameters: Parameters,
    gains: Gains,
    subtask: Subtask,
    trajectory: Trajectory,
    drive: Drive,
    limits: Limits,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Geometry {
    link_lengths: [f32; 3],
    gravity: f32,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Parameters {
    beta: [f32; 3],
    p: [f32; 3],
    friction: [f32; 3],
    gravity_moment: [f32; 3],
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Gains {
    alpha: [f32; 2],
    k_r: [f32; 3],
    k_s: f32,
    gamma: [f32; 12],
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Subtask {
    joint: u8,
    target: f32,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Trajectory {
    center: [f32; 2],
    radius: f32,
    angular_rate: f32,
    ramp_rate: f32,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Drive {
    torque_constant: f32,
    gear_ratio: f32,
    winding_resistance: f32,
    bus_voltage: f32,
    current_limit: f32,
    max_duty: f32,
    direction: f32,
    back_emf_compensation: bool,
    home: [f32; 3],
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Limits {
    max_task_error: f32,
    max_consecutive_bad_frames: u8,
    stall_speed: f32,
    stall_time: f32,
}

fn f(v: f32) -> String {
    format!("{v:?}_f32")
}

fn list<const N: usize>(v: [f32; N]) -> String {
    format!("[{}]", v.map(f).join(", "))
}

/// The Rust items `ARM` (the configuration in `text`) and `SubTaskJoint` (its sub-task's
/// joint as a type), or what is wrong with the file.
pub fn arm_rust(text: &str) -> Result<String, String> {
    let c: File = toml::from_str(text).map_err(|e| e.to_string())?;
    let joint = match c.subtask.joint {
        1 => "First",
        2 => "Second",
        3 => "Third",
        n => return Err(format!("subtask.joint: {n} is not a joint (1, 2 or 3)")),
    };
    let (g, p, k, t, d, l) = (
        &c.geometry,
        &c.parameters,
        &c.gains,
        &c.trajectory,
        &c.drive,
        &c.limits,
    );
    Ok(format!(
        "/// The arm configuration read at build time.
pub const ARM: crate::arm::ArmConfig = crate::arm::ArmConfig {{
    geometry: controller_core::ArmGeometry {{ link_lengths: {}, gravity: {} }},
    parameters: controller_core::DynamicParameters {{ beta: {}, p: {}, friction: {}, gravity_moment: {} }},
    gains: controller_core::Gains {{ alpha: {}, k_r: {}, k_s: {} }},
    adaptation_gains: {},
    subtask: controller_core::JointTarget {{ joint: controller_core::Joint::{joint}, target: {} }},
    trajectory: controller_core::Circle {{ center: {}, radius: {}, angular_rate: {}, ramp_rate: {} }},
    drive: crate::motor::MotorConfig {{
        torque_constant: {}, gear_ratio: {}, winding_resistance: {}, bus_voltage: {},
        current_limit: {}, max_duty: {}, direction: {}, back_emf_compensation: {},
    }},
    home: {},
    limits: crate::arm::Limits {{
        max_task_error: {}, max_consecutive_bad_frames: {}, stall_speed: {}, stall_time: {},
    }},
}};
/// The sub-task's joint of [`ARM`], as a type.
pub type SubTaskJoint = controller_core::joint::{joint};
",
        list(g.link_lengths),
        f(g.gravity),
        list(p.beta),
        list(p.p),
        list(p.friction),
        list(p.gravity_moment),
        list(k.alpha),
        list(k.k_r),
        f(k.k_s),
        list(k.gamma),
        f(c.subtask.target),
        list(t.center),
        f(t.radius),
        f(t.angular_rate),
        f(t.ramp_rate),
        f(d.torque_constant),
        f(d.gear_ratio),
        f(d.winding_resistance),
        f(d.bus_voltage),
        f(d.current_limit),
        f(d.max_duty),
        f(d.direction),
        d.back_emf_compensation,
        list(d.home),
        f(l.max_task_error),
        l.max_consecutive_bad_frames,
        f(l.stall_speed),
        f(l.stall_time),
    ))
}
