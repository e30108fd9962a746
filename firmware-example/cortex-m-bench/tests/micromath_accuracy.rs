//! Accuracy of the `micromath` sin/cos lever measured by `joint_trig_micromath`, against
//! the core's `sin_cos_f32` on the same grid (f64 `libm` as the reference), so that the
//! number LEVERS.md quotes is a measurement.

use controller_core::scalar::sin_cos_f32;
use micromath::F32Ext;

/// Largest absolute error of sin and cos over |x| ≤ 2π (every joint angle of the arm).
fn worst(f: impl Fn(f32) -> (f32, f32)) -> f64 {
    let n = 200_000;
    (0..=n)
        .map(|i| -core::f32::consts::TAU + 2.0 * core::f32::consts::TAU * (i as f32) / (n as f32))
        .map(|x| {
            let (s, c) = f(x);
            let xd = f64::from(x);
            (f64::from(s) - xd.sin())
                .abs()
                .max((f64::from(c) - xd.cos()).abs())
        })
        .fold(0.0, f64::max)
}

#[test]
fn micromath_is_orders_of_magnitude_coarser_than_the_core_kernel() {
    let micromath = worst(|x| (F32Ext::sin(x), F32Ext::cos(x)));
    let core = worst(sin_cos_f32);
    println!("max abs error over |x| <= 2 pi: micromath {micromath:.2e}, sin_cos_f32 {core:.2e}");
    assert!(core <= 1e-7, "core kernel: {core:e}");
    assert!(
        micromath > 100.0 * core,
        "micromath {micromath:e} vs core {core:e}"
    );
    assert!(micromath < 1e-2, "micromath {micromath:e}");
}
