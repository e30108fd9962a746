//! Physics checks of the simulated arm (`controller_core::plant`): energy is conserved when
//! nothing dissipates, and otherwise lost exactly by the work of friction, dampers, drives and
//! pushes; a wall that holds the arm still balances gravity through Jᵀ F; f32 follows f64.
//!
//! The work integrals are integrated beside the state, from the physical laws written out
//! here (friction power θ̇ᵀF_dθ̇, drive power τ_dᵀθ̇, force power Fᵀẋ, the wall's spring ½kd²
//! and its damper), not from the plant's own bookkeeping.

use controller_core::model::dynamics::{friction, gravity};
use controller_core::model::kinematics::Kinematics;
use controller_core::model::trig::JointTrig;
use controller_core::plant::*;
use controller_core::Joint;
use nalgebra::{SVector, Vector2, Vector3};

fn frictionless() -> Plant<f64> {
    let mut p = Plant::paper();
    p.params.friction = [0.0; 3];
    p
}

fn energy(plant: &Plant<f64>, y: &JointState<f64>) -> f64 {
    plant.energy(&angles(y), &velocities(y))
}

fn tip(plant: &Plant<f64>, y: &JointState<f64>) -> (Vector2<f64>, Vector2<f64>) {
    let kin = Kinematics::new(&plant.geometry, &JointTrig::new(&angles(y)), &velocities(y));
    (kin.position, kin.jacobian * velocities(y))
}

fn no_torque(_: &JointState<f64>) -> Vector3<f64> {
    Vector3::zeros()
}

#[test]
fn unforced_frictionless_plant_conserves_energy_with_rk4_order() {
    // The arm swings wildly for 2 s (≈ 12 J exchanged between T and U). If M, C and G are
    // consistent the only drift is RK4's truncation error, which falls as h⁴; an
    // inconsistent model leaves a drift that does not shrink with h.
    let plant = frictionless();
    let worst = |h: f64| {
        let mut y = joint_state(&Vector3::new(0.1, 0.5, 1.5), &Vector3::new(1.0, -2.0, 3.0));
        let e0 = energy(&plant, &y);
        let mut worst: f64 = 0.0;
        for k in 0..(2.0 / h).round() as u32 {
            y = plant.advance(f64::from(k) * h, &y, h, 1, no_torque).unwrap();
            worst = worst.max((energy(&plant, &y) - e0).abs());
        }
        worst
    };
    let (coarse, fine) = (worst(2e-4), worst(1e-4));
    println!("energy drift over 2 s: {coarse:e} J at h = 0.2 ms, {fine:e} J at h = 0.1 ms");
    assert!(
        coarse / fine > 10.0,
        "drift does not fall like h⁴: {coarse:e} → {fine:e}"
    );
    assert!(fine < 1e-6, "energy drift {fine:e} J");
    // The same over one call sub-stepped 10 000 and 20 000 times, from a slower start.
    let y0 = SVector::<f64, 6>::from([0.1, 0.5, 1.5, 0.3, -0.2, 0.5]);
    let drift = |n: u32| {
        let y = plant.advance(0.0, &y0, 2.0, n, no_torque).unwrap();
        (energy(&plant, &y) - energy(&plant, &y0)).abs()
    };
    let (d1, d2) = (drift(10_000), drift(20_000));
    assert!(d1 < 1e-4 * energy(&plant, &y0), "drift {d1}");
    assert!(d1 / d2 > 12.0, "drift must fall like h⁴: {d1} → {d2}");
}

/// Integrates the plant from `y0` for `seconds` at step `h` under `torque`, together with
/// `extra` work integrals whose rates `power(t, y)` gives; returns the largest value of
/// `balance(y, work)` along the way.
fn largest_imbalance<const W: usize>(
    plant: &Plant<f64>,
    y0: JointState<f64>,
    (seconds, h): (f64, f64),
    torque: &dyn Fn(f64, &JointState<f64>) -> Vector3<f64>,
    power: &dyn Fn(f64, &JointState<f64>) -> SVector<f64, W>,
    balance: &mut dyn FnMut(&JointState<f64>, &SVector<f64, W>) -> f64,
) -> f64 {
    let mut f = |t: f64, z: &SVector<f64, 12>| -> Result<SVector<f64, 12>, PlantError> {
        let y = z.fixed_rows::<6>(0).into_owned();
        let dy = plant.derivative(t, &y, &torque(t, &y))?;
        let mut dz = SVector::<f64, 12>::zeros();
        dz.fixed_rows_mut::<6>(0).copy_from(&dy);
        dz.fixed_rows_mut::<W>(6).copy_from(&power(t, &y));
        Ok(dz)
    };
    let mut z = SVector::<f64, 12>::zeros();
    z.fixed_rows_mut::<6>(0).copy_from(&y0);
    let mut worst: f64 = 0.0;
    for k in 0..(seconds / h).round() as u32 {
        z = rk4_step(&mut f, f64::from(k) * h, &z, h).unwrap();
        let y = z.fixed_rows::<6>(0).into_owned();
        let w = z.fixed_rows::<W>(6).into_owned();
        worst = worst.max(balance(&y, &w).abs());
    }
    worst
}

#[test]
fn friction_drives_and_a_push_change_the_energy_by_exactly_their_work() {
    // The paper's arm (F_d = diag(5.3, 2.4, 1.1)) under constant commanded torques, joint 2's
    // drive losing 70 % at 0.5 s, and a push on the tip over [0.8, 1.1) s. Then
    // E(t) − E(0) = ∫τ_dᵀθ̇ + ∫Fᵀẋ − ∫θ̇ᵀF_dθ̇.
    let mut plant = Plant::paper();
    let commanded = Vector3::new(30.0, 12.0, 3.0);
    let push = Vector2::new(8.0, -5.0);
    plant.faults.torque_loss = Some(TorqueLoss {
        joint: Joint::Second,
        time: 0.5,
        fraction: 0.3,
    });
    plant.faults.force_pulse = Some(ForcePulse {
        time: 0.8,
        duration: 0.3,
        force: [push.x, push.y],
    });
    let delivered = |t: f64| {
        let mut tau = commanded;
        if t >= 0.5 {
            tau.y *= 0.3;
        }
        tau
    };
    let force = |t: f64| {
        if (0.8..1.1).contains(&t) {
            push
        } else {
            Vector2::zeros()
        }
    };
    let power = |t: f64, y: &JointState<f64>| {
        let v = velocities(y);
        SVector::<f64, 3>::new(
            v.dot(&friction(&plant.params, &v)),
            delivered(t).dot(&v),
            force(t).dot(&tip(&plant, y).1),
        )
    };
    let y0 = joint_state(&Vector3::new(0.1, 0.5, 1.5), &Vector3::new(1.0, -2.0, 3.0));
    let e0 = energy(&plant, &y0);
    let mut totals = SVector::<f64, 3>::zeros();
    let mut balance = |y: &JointState<f64>, w: &SVector<f64, 3>| {
        totals = *w;
        energy(&plant, y) - e0 - (w[1] + w[2] - w[0])
    };
    let worst = largest_imbalance(&plant, y0, (2.0, 1e-4), &|_, _| commanded, &power, &mut balance);
    println!(
        "friction dissipated {:.4} J, drives did {:.4} J, the push {:.4} J; largest imbalance {worst:.2e} J",
        totals[0], totals[1], totals[2]
    );
    assert!(
        totals[0] > 1.0 && totals[1].abs() > 1.0 && totals[2].abs() > 0.01,
        "{totals:?}"
    );
    assert!(worst < 1e-6, "energy imbalance {worst:e} J");
}

/// A floor at height `z` (free space above) with stiffness k and damping c, from t = 0.
fn floor(z: f64, stiffness: f64, damping: f64) -> Wall<f64> {
    Wall {
        time: 0.0,
        point: [0.0, z],
        normal: [0.0, 1.0],
        stiffness,
        damping,
    }
}

/// The arm released at rest falls onto a floor 0.2 m below its tip and bounces for 1.5 s.
/// Returns (largest |E_arm + ½kd² + W_friction + W_damper − E(0)|, deepest penetration,
/// energy the damper took, peak |F − (kd + cḋ)| reported by the plant while pushing).
fn fall_onto_a_floor(with_friction: bool, damping: f64) -> (f64, f64, f64, f64) {
    let mut plant = Plant::paper();
    if !with_friction {
        plant.params.friction = [0.0; 3];
    }
    let y0 = joint_state(&Vector3::new(0.1, 0.5, 1.5), &Vector3::zeros());
    let z_floor = tip(&plant, &y0).0.y - 0.2;
    let (k, c) = (2.0e4, damping);
    plant.faults.wall = Some(floor(z_floor, k, c));
    // The floor's law, written out: d = max(0, z_floor − z), ḋ = −ż, λ = max(0, kd + cḋ).
    // What the floor takes from arm + spring is (λ − kd)ḋ (= cḋ² while it pushes).
    let depth = |y: &JointState<f64>| {
        let (x, v) = tip(&plant, y);
        ((z_floor - x.y).max(0.0), -v.y)
    };
    let power = |_t: f64, y: &JointState<f64>| {
        let v = velocities(y);
        let (d, rate) = depth(y);
        let lambda = if d > 0.0 { (k * d + c * rate).max(0.0) } else { 0.0 };
        SVector::<f64, 2>::new(v.dot(&friction(&plant.params, &v)), (lambda - k * d) * rate)
    };
    let e0 = energy(&plant, &y0);
    let (mut deepest, mut damper, mut law): (f64, f64, f64) = (0.0, 0.0, 0.0);
    let mut balance = |y: &JointState<f64>, w: &SVector<f64, 2>| {
        let (d, rate) = depth(y);
        deepest = deepest.max(d);
        damper = w[1];
        let contact = plant
            .report(0.0, &angles(y), &velocities(y), &Vector3::zeros())
            .contact;
        if d > 0.0 && k * d + c * rate > 0.0 {
            law = law.max((contact.force - Vector2::new(0.0, k * d + c * rate)).norm());
        }
        energy(&plant, y) + 0.5 * k * d * d + w[0] + w[1] - e0
    };
    let worst = largest_imbalance(
        &plant,
        y0,
        (1.5, 1e-5),
        &|_, _| Vector3::zeros(),
        &power,
        &mut balance,
    );
    (worst, deepest, damper, law)
}

#[test]
fn an_undamped_wall_stores_half_k_d_squared_and_gives_it_back() {
    let (worst, deepest, damper, law) = fall_onto_a_floor(false, 0.0);
    let stored = 0.5 * 2.0e4 * deepest * deepest;
    println!(
        "undamped floor: deepest {:.3} mm (½kd² = {stored:.3} J), largest |E + ½kd² − E(0)| {worst:.2e} J",
        deepest * 1e3
    );
    assert!(stored > 0.5, "the arm must hit the floor hard: ½kd² = {stored} J");
    assert_eq!(damper, 0.0);
    assert!(law < 1e-9, "reported force differs from kd by {law} N");
    assert!(worst < 1e-6 * stored.max(1.0), "energy imbalance {worst:e} J");
}

#[test]
fn friction_and_the_walls_damper_take_exactly_the_energy_that_is_lost() {
    let (worst, deepest, damper, law) = fall_onto_a_floor(true, 30.0);
    println!(
        "damped floor with friction: deepest {:.3} mm, damper took {damper:.4} J, largest imbalance {worst:.2e} J",
        deepest * 1e3
    );
    assert!(deepest > 1e-3 && damper > 0.1, "{deepest} m, {damper} J");
    assert!(law < 1e-9, "reported force differs from kd + cḋ by {law} N");
    assert!(worst < 1e-5, "energy imbalance {worst:e} J");
}

#[test]
fn a_wall_holding_the_arm_still_balances_gravity_through_j_transpose_f() {
    // At θ* with the tip 1.5 mm into a floor of k = 10⁴ N/m the floor pushes up with 15 N.
    // Drive torques τ = G(θ*) − Jᵀ(0, 15) then hold the arm at rest: θ̈ = 0.
    let mut plant = Plant::paper();
    let theta = Vector3::new(0.3, 0.9, 1.2);
    let trig = JointTrig::new(&theta);
    let kin = Kinematics::new(&plant.geometry, &trig, &Vector3::zeros());
    let (k, lambda) = (1.0e4, 15.0);
    let wall = floor(kin.position.y + lambda / k, k, 50.0);
    plant.faults.wall = Some(wall);
    let force = Vector2::new(0.0, lambda);
    let tau = gravity(&plant.geometry, &plant.params, &trig) - kin.jacobian.transpose() * force;
    let rest = Vector3::zeros();
    let acc = plant.acceleration(0.0, &theta, &rest, &tau).unwrap();
    let contact = plant.report(0.0, &theta, &rest, &tau).contact;
    println!(
        "held against the floor: |θ̈| = {:.2e} rad/s², contact {:?} N",
        acc.norm(),
        contact.force
    );
    assert!(acc.norm() < 1e-9, "θ̈ = {acc:?}");
    assert!((contact.force - force).norm() < 1e-9);
    assert!((contact.penetration - lambda / k).abs() < 1e-12);
    // Without the floor, or with it 1 mm lower, the same torques do not hold the arm.
    let mut free = plant;
    free.faults.wall = None;
    assert!(free.acceleration(0.0, &theta, &rest, &tau).unwrap().norm() > 1.0);
    let mut lower = plant;
    lower.faults.wall = Some(Wall {
        point: [0.0, wall.point[1] - 1e-3],
        ..wall
    });
    assert!(lower.acceleration(0.0, &theta, &rest, &tau).unwrap().norm() > 1.0);
}

#[test]
fn f32_follows_f64() {
    // The emulated MCU runs the plant in f32. With every fault on (a floor 5 cm below the
    // tip, a push, joint 3 losing half its torque), 0.5 s at 10 kHz (one RK4 step per period)
    // of the arm falling onto the floor: f32 stays close to f64.
    fn plant<T: controller_core::Real>() -> Plant<T> {
        let c = |v: f64| T::lit(v);
        let mut p = Plant::<T>::paper();
        p.faults = PlantFaults {
            wall: Some(Wall {
                time: c(0.1),
                point: [c(0.0), c(0.45)],
                normal: [c(0.0), c(1.0)],
                stiffness: c(2.0e4),
                damping: c(30.0),
            }),
            force_pulse: Some(ForcePulse {
                time: c(0.2),
                duration: c(0.1),
                force: [c(5.0), c(-3.0)],
            }),
            torque_loss: Some(TorqueLoss {
                joint: Joint::Third,
                time: c(0.3),
                fraction: c(0.5),
            }),
        };
        p
    }
    let (p32, p64) = (plant::<f32>(), plant::<f64>());
    let mut y64 = joint_state(&Vector3::new(0.1, 0.5, 1.5), &Vector3::new(0.5, -0.5, 0.8));
    let mut y32 = y64.map(|v| v as f32);
    let tau = Vector3::new(15.0, 4.0, 1.0);
    let dt = 1e-4;
    let (mut angle, mut speed, mut fastest, mut pushed): (f64, f64, f64, f64) = (0.0, 0.0, 0.0, 0.0);
    for k in 0..5000u32 {
        let t = f64::from(k) * dt;
        y64 = p64.advance(t, &y64, dt, 1, |_| tau).unwrap();
        y32 = p32
            .advance(t as f32, &y32, dt as f32, 1, |_| tau.map(|v| v as f32))
            .unwrap();
        let d = y32.map(f64::from) - y64;
        angle = angle.max(angles(&d).amax());
        speed = speed.max(velocities(&d).amax());
        fastest = fastest.max(velocities(&y64).amax());
        let report = p64.report(t, &angles(&y64), &velocities(&y64), &tau);
        pushed = pushed.max(report.contact.force.norm());
    }
    println!(
        "f32 vs f64 over 0.5 s: largest difference {angle:.2e} rad, {speed:.2e} rad/s (fastest joint \
         {fastest:.2} rad/s); peak wall force {pushed:.1} N"
    );
    assert!(pushed > 1.0, "the run must touch the wall");
    assert!(angle < 1e-4, "f32 angles differ from f64 by {angle:e} rad");
    assert!(
        speed < 1e-3 * fastest,
        "f32 velocities differ from f64 by {speed:e} rad/s"
    );
}
