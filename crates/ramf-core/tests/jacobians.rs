//! Every analytic Jacobian against central differences, at ordinary points, near zero,
//! at θ ≈ ±π and at a non-zero residual. Central differences with step h have error
//! O(h²·f''') ≈ 1e-10 here, plus rounding ε/h ≈ 1e-10; 1e-6 leaves ample margin.

use nalgebra::{DMatrix, DVector, Matrix2, SMatrix, Vector2, Vector3};
use ramf_core::geometry::{wrap_angle, Pose2};
use ramf_core::models::{Ackermann, MotionModel, Odometry, PaperStep, RangeBearing, Unicycle};
use std::f64::consts::PI;

const H: f64 = 1e-6;
const TOL: f64 = 1e-6;

/// Numeric Jacobian of f: ℝⁿ → ℝᵐ; `angles` lists output components to difference on the circle.
fn numeric(
    f: impl Fn(&DVector<f64>) -> DVector<f64>,
    x: &DVector<f64>,
    angles: &[usize],
) -> DMatrix<f64> {
    let m = f(x).len();
    let mut j = DMatrix::zeros(m, x.len());
    for i in 0..x.len() {
        let (mut xp, mut xm) = (x.clone(), x.clone());
        xp[i] += H;
        xm[i] -= H;
        let mut d = f(&xp) - f(&xm);
        for &k in angles {
            d[k] = wrap_angle(d[k]);
        }
        j.set_column(i, &(d / (2.0 * H)));
    }
    j
}

fn assert_close(analytic: &DMatrix<f64>, numeric: &DMatrix<f64>, what: &str) {
    let scale = numeric.amax().max(1.0);
    let err = (analytic - numeric).amax();
    assert!(
        err <= TOL * scale,
        "{what}: |analytic - numeric| = {err:e}\nanalytic {analytic}\nnumeric {numeric}"
    );
}

fn to_d<const R: usize, const C: usize>(m: SMatrix<f64, R, C>) -> DMatrix<f64> {
    DMatrix::from_column_slice(R, C, m.as_slice())
}

fn pose_of(v: &DVector<f64>) -> Pose2 {
    Pose2::new(v[0], v[1], v[2])
}

fn motion_models() -> Vec<(MotionModel, Vec<Vector3<f64>>)> {
    vec![
        (
            MotionModel::PaperStep(PaperStep::new(0.5, 0.03).unwrap()),
            vec![
                Vector3::new(5.0, 0.087, 0.0),
                Vector3::new(1e-9, -1e-9, 0.0),
                Vector3::new(-2.0, 3.0, 0.0),
            ],
        ),
        (
            MotionModel::Unicycle(Unicycle::new(0.1, 0.05).unwrap()),
            vec![
                Vector3::new(1.0, 0.1, 0.1),
                Vector3::new(1.0, 1e-7, 0.1),
                Vector3::new(1.0, 0.0, 0.1),
                Vector3::new(0.3, -2.5, 0.7),
                Vector3::new(1e-9, 1e-9, 1e-3),
            ],
        ),
        (
            MotionModel::Odometry(Odometry::new(0.01, 0.1).unwrap()),
            vec![
                Vector3::new(0.1, 1.0, -0.2),
                Vector3::new(1e-9, 1e-9, 1e-9),
                Vector3::new(3.1, 2.0, -3.1),
            ],
        ),
        (
            MotionModel::Ackermann(Ackermann::victoria_park(0.05, 0.01).unwrap()),
            vec![
                Vector3::new(3.0, 0.2, 0.025),
                Vector3::new(2.0, 1e-9, 0.025),
                Vector3::new(1e-9, -0.5, 0.1),
            ],
        ),
    ]
}

fn poses() -> Vec<Pose2> {
    vec![
        Pose2::new(1.0, -2.0, 0.7),
        Pose2::new(1e-9, -1e-9, 1e-9),
        Pose2::new(3.0, 4.0, PI - 1e-9),
        Pose2::new(-3.0, 4.0, -PI + 1e-9),
    ]
}

#[test]
fn motion_jacobians_match_numeric() {
    for (model, controls) in motion_models() {
        for u in &controls {
            for x in poses() {
                let (j_x, j_u) = model.jacobians(&x, u);
                let xv = DVector::from_column_slice(x.to_vector().as_slice());
                let uv = DVector::from_column_slice(u.as_slice());
                let n_x = numeric(
                    |v| {
                        DVector::from_column_slice(
                            model.apply(&pose_of(v), u).to_vector().as_slice(),
                        )
                    },
                    &xv,
                    &[2],
                );
                let n_u = numeric(
                    |v| {
                        DVector::from_column_slice(
                            model
                                .apply(&x, &Vector3::new(v[0], v[1], v[2]))
                                .to_vector()
                                .as_slice(),
                        )
                    },
                    &uv,
                    &[2],
                );
                let what = format!("{} at x={x:?}, u={u:?}", model.kind());
                assert_close(&to_d(j_x), &n_x, &format!("J_f_x of {what}"));
                assert_close(&to_d(j_u), &n_u, &format!("J_f_u of {what}"));
            }
        }
    }
}

#[test]
fn unicycle_integrates_the_exact_arc() {
    // A full circle of radius v/ω returns to the start; a straight line when ω = 0.
    let m = MotionModel::Unicycle(Unicycle::new(0.0, 0.0).unwrap());
    let x = Pose2::new(1.0, 2.0, 0.3);
    let back = m.apply(&x, &Vector3::new(2.0, 0.5, 2.0 * PI / 0.5));
    assert!(back.residual(&x).norm() < 1e-12, "{back:?}");
    let line = m.apply(&x, &Vector3::new(2.0, 0.0, 3.0));
    assert!(
        (line.position() - (x.position() + 6.0 * Vector2::new(0.3f64.cos(), 0.3f64.sin()))).norm()
            < 1e-12
    );
}

#[test]
fn ackermann_without_offsets_is_a_bicycle() {
    // With H = a = b = 0 the laser is the rear-axle centre: yaw rate v tan α / L.
    let m = MotionModel::Ackermann(Ackermann::new(2.0, 0.0, 0.0, 0.0, 0.0, 0.0).unwrap());
    let x = Pose2::new(0.0, 0.0, 0.0);
    let next = m.apply(&x, &Vector3::new(4.0, 0.3, 0.1));
    assert!((next.theta - 0.1 * 4.0 * 0.3f64.tan() / 2.0).abs() < 1e-15);
    assert!((next.x - 0.4).abs() < 1e-15 && next.y.abs() < 1e-15);
}

fn sensors() -> Vec<RangeBearing> {
    vec![
        RangeBearing::new(25.0, 0.0, 2.0 * PI, 0.0, 0.2, 0.017, Pose2::default()).unwrap(),
        RangeBearing::new(80.0, 1.0, PI, 0.0, 0.2, 0.017, Pose2::new(0.95, 0.5, 0.1)).unwrap(),
    ]
}

fn landmarks() -> Vec<Vector2<f64>> {
    vec![
        Vector2::new(10.0, -3.0),
        Vector2::new(-7.0, 1e-9),
        Vector2::new(1e-3, 2.0),
    ]
}

#[test]
fn sensor_jacobians_match_numeric() {
    for sensor in sensors() {
        for x in poses() {
            for f in landmarks() {
                let (h_x, h_f) = sensor.jacobians(&x, &f);
                let xv = DVector::from_column_slice(x.to_vector().as_slice());
                let fv = DVector::from_column_slice(f.as_slice());
                let h_of_x = |v: &DVector<f64>| {
                    DVector::from_column_slice(sensor.expected(&pose_of(v), &f).as_slice())
                };
                let h_of_f = |v: &DVector<f64>| {
                    DVector::from_column_slice(
                        sensor.expected(&x, &Vector2::new(v[0], v[1])).as_slice(),
                    )
                };
                assert_close(
                    &to_d(h_x),
                    &numeric(h_of_x, &xv, &[1]),
                    &format!("H_x at {x:?} {f:?}"),
                );
                assert_close(
                    &to_d(h_f),
                    &numeric(h_of_f, &fv, &[1]),
                    &format!("H_f at {x:?} {f:?}"),
                );

                // The residual ν = z ⊖ h(x, f) at a reading far from the prediction (bearing
                // residual near ±π): ∂ν/∂x = -H_x.
                let z_hat = sensor.expected(&x, &f);
                let z = Vector2::new(z_hat[0] + 0.7, wrap_angle(z_hat[1] + PI - 0.01));
                let nu = |v: &DVector<f64>| {
                    DVector::from_column_slice(
                        RangeBearing::residual(&z, &sensor.expected(&pose_of(v), &f)).as_slice(),
                    )
                };
                assert_close(
                    &to_d(-h_x),
                    &numeric(nu, &xv, &[1]),
                    &format!("dν/dx at {x:?} {f:?}"),
                );
            }
        }
    }
}

#[test]
fn inverse_model_inverts_and_its_jacobians_match_numeric() {
    for sensor in sensors() {
        for x in poses() {
            for z in [
                Vector2::new(12.0, 0.4),
                Vector2::new(3.0, PI - 1e-9),
                Vector2::new(1e-9, -0.3),
            ] {
                let f = sensor.inverse(&x, &z);
                let back = sensor.expected(&x, &f);
                if z[0] > 1e-6 {
                    assert!(
                        RangeBearing::residual(&back, &z).norm() < 1e-9,
                        "h(g(z)) = {back} for z = {z}"
                    );
                }
                let (g_x, g_z) = sensor.inverse_jacobians(&x, &z);
                let xv = DVector::from_column_slice(x.to_vector().as_slice());
                let zv = DVector::from_column_slice(z.as_slice());
                let g_of_x = |v: &DVector<f64>| {
                    DVector::from_column_slice(sensor.inverse(&pose_of(v), &z).as_slice())
                };
                let g_of_z = |v: &DVector<f64>| {
                    DVector::from_column_slice(
                        sensor.inverse(&x, &Vector2::new(v[0], v[1])).as_slice(),
                    )
                };
                assert_close(
                    &to_d(g_x),
                    &numeric(g_of_x, &xv, &[]),
                    &format!("G_x at {x:?} {z}"),
                );
                assert_close(
                    &to_d(g_z),
                    &numeric(g_of_z, &zv, &[]),
                    &format!("G_z at {x:?} {z}"),
                );
            }
        }
    }
}

#[test]
fn quantization_variance_is_uniform_beam_error() {
    // A bearing rounded to beams of width w is off by U(-w/2, w/2): variance w²/12.
    let w = 1f64.to_radians();
    let s = RangeBearing::new(25.0, 0.0, 2.0 * PI, w, 0.2, 0.0, Pose2::default()).unwrap();
    let n = 100_000;
    let var: f64 = (0..n)
        .map(|i| {
            let b = -3.0 + 6.0 * (i as f64 + 0.5) / n as f64;
            (s.quantize_bearing(b) - b).powi(2)
        })
        .sum::<f64>()
        / n as f64;
    let r = s.noise_covariance(true);
    assert!(
        (var - w * w / 12.0).abs() < 1e-3 * w * w / 12.0,
        "{var} vs {}",
        w * w / 12.0
    );
    assert!((r - Matrix2::new(0.2 * 0.2, 0.0, 0.0, w * w / 12.0)).amax() < 1e-18);
    assert_eq!(s.noise_covariance(false)[(1, 1)], 0.0);
}

/// Pairs (a, b) at ordinary points, near zero and with headings near ±π (on both sides).
fn pose_pairs() -> Vec<(Pose2, Pose2)> {
    vec![
        (Pose2::new(1.0, -2.0, 0.7), Pose2::new(3.0, 0.5, -1.2)),
        (
            Pose2::new(1e-9, -1e-9, 1e-9),
            Pose2::new(-1e-9, 1e-9, -1e-9),
        ),
        (
            Pose2::new(4.0, 1.0, PI - 1e-7),
            Pose2::new(-2.0, 3.0, -PI + 1e-7),
        ),
        (
            Pose2::new(-3.0, 2.0, -PI + 1e-7),
            Pose2::new(0.5, -0.5, PI - 1e-7),
        ),
    ]
}

#[test]
fn pose_composition_and_between_jacobians_match_differences() {
    for (a, b) in pose_pairs() {
        let (va, vb) = (
            DVector::from_column_slice(a.to_vector().as_slice()),
            DVector::from_column_slice(b.to_vector().as_slice()),
        );
        let compose =
            |x: &Pose2, y: &Pose2| DVector::from_column_slice((*x * *y).to_vector().as_slice());
        let between =
            |x: &Pose2, y: &Pose2| DVector::from_column_slice(x.between(y).to_vector().as_slice());
        let (j_a, j_b) = a.compose_jacobians(&b);
        assert_close(
            &to_d(j_a),
            &numeric(|v| compose(&pose_of(v), &b), &va, &[2]),
            "a ⊕ b by a",
        );
        assert_close(
            &to_d(j_b),
            &numeric(|v| compose(&a, &pose_of(v)), &vb, &[2]),
            "a ⊕ b by b",
        );
        let (j_a, j_b) = a.between_jacobians(&b);
        assert_close(
            &to_d(j_a),
            &numeric(|v| between(&pose_of(v), &b), &va, &[2]),
            "a⁻¹ ⊕ b by a",
        );
        assert_close(
            &to_d(j_b),
            &numeric(|v| between(&a, &pose_of(v)), &vb, &[2]),
            "a⁻¹ ⊕ b by b",
        );
    }
}

#[test]
fn box_plus_undoes_the_residual_across_the_wrap() {
    for (a, b) in pose_pairs() {
        let back = a + (b - a);
        assert!(
            (back - b).norm() < 1e-12,
            "{a:?} ⊞ ({b:?} ⊖ {a:?}) = {back:?}"
        );
        assert!(back.theta > -PI && back.theta <= PI);
    }
}
