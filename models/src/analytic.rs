//! Analytic surfaces over the square [−1, 1]² (thesis App. A.2): the Figure-8 immersion, Enneper's
//! minimal surface, the catenoid and the Möbius strip, each with its closed-form Jacobian — behind
//! the same [`Surface`] trait as the exact piecewise-linear and the neural surfaces, so a map or a
//! parametrization that takes a surface takes one of these.

use tch::{Kind, Tensor};

use crate::surface::Surface;

/// The analytic surfaces of the thesis (App. A.2, eqs. A.1–A.4), with (u, v) ∈ [−1, 1]².
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Analytic {
    /// The figure-8 immersion of the Klein bottle, t = π(1 + u), s = π(1 + v) (closed, and it
    /// meets itself; over the square it is a disk whose opposite sides meet).
    Figure8,
    /// Enneper's minimal surface (a patch of it).
    Enneper,
    /// The catenoid (u is the angle: two radians of it).
    Catenoid,
    /// The Möbius strip (3u the angle: six of its 2π radians).
    Mobius,
}

impl Analytic {
    /// The names the command line takes.
    pub const NAMES: [&'static str; 4] = ["figure8", "enneper", "catenoid", "mobius"];

    /// The point at (u, v).
    pub fn point(self, u: f64, v: f64) -> [f64; 3] {
        match self {
            Analytic::Figure8 => {
                let (t, s) = (
                    std::f64::consts::PI * (1.0 + u),
                    std::f64::consts::PI * (1.0 + v),
                );
                let (h, s2) = (0.5 * t, 2.0 * s);
                let r = 3.0 + h.cos() * s.sin() - h.sin() * s2.sin();
                [
                    r * t.cos(),
                    r * t.sin(),
                    h.sin() * s.sin() + h.cos() * s2.sin(),
                ]
            }
            Analytic::Enneper => [
                u * (1.0 - u * u / 3.0 + v * v) / 3.0,
                -v * (1.0 - v * v / 3.0 + u * u) / 3.0,
                (u * u - v * v) / 3.0,
            ],
            Analytic::Catenoid => [v.cosh() * u.cos(), v.cosh() * u.sin(), v],
            Analytic::Mobius => {
                let a = 1.0 + 1.5 * v * (1.5 * u).cos();
                [
                    a * (3.0 * u).cos(),
                    a * (3.0 * u).sin(),
                    1.5 * v * (1.5 * u).sin(),
                ]
            }
        }
    }

    /// The Jacobian at (u, v): rows x, y, z; columns ∂/∂u, ∂/∂v.
    pub fn jacobian(self, u: f64, v: f64) -> [[f64; 2]; 3] {
        match self {
            Analytic::Figure8 => {
                let pi = std::f64::consts::PI;
                let (t, s) = (pi * (1.0 + u), pi * (1.0 + v));
                let (h, s2) = (0.5 * t, 2.0 * s);
                let r = 3.0 + h.cos() * s.sin() - h.sin() * s2.sin();
                let r_t = -0.5 * h.sin() * s.sin() - 0.5 * h.cos() * s2.sin();
                let r_s = h.cos() * s.cos() - 2.0 * h.sin() * s2.cos();
                let z_t = 0.5 * h.cos() * s.sin() - 0.5 * h.sin() * s2.sin();
                let z_s = h.sin() * s.cos() + 2.0 * h.cos() * s2.cos();
                [
                    [pi * (r_t * t.cos() - r * t.sin()), pi * r_s * t.cos()],
                    [pi * (r_t * t.sin() + r * t.cos()), pi * r_s * t.sin()],
                    [pi * z_t, pi * z_s],
                ]
            }
            Analytic::Enneper => [
                [(1.0 - u * u + v * v) / 3.0, 2.0 * u * v / 3.0],
                [-2.0 * u * v / 3.0, -(1.0 - v * v + u * u) / 3.0],
                [2.0 * u / 3.0, -2.0 * v / 3.0],
            ],
            Analytic::Catenoid => [
                [-v.cosh() * u.sin(), v.sinh() * u.cos()],
                [v.cosh() * u.cos(), v.sinh() * u.sin()],
                [0.0, 1.0],
            ],
            Analytic::Mobius => {
                let (c, s) = ((1.5 * u).cos(), (1.5 * u).sin());
                let a = 1.0 + 1.5 * v * c;
                let (a_u, a_v) = (-2.25 * v * s, 1.5 * c);
                let (c3, s3) = ((3.0 * u).cos(), (3.0 * u).sin());
                [
                    [a_u * c3 - 3.0 * a * s3, a_v * c3],
                    [a_u * s3 + 3.0 * a * c3, a_v * s3],
                    [2.25 * v * c, 1.5 * s],
                ]
            }
        }
    }
}

impl std::str::FromStr for Analytic {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "figure8" => Ok(Analytic::Figure8),
            "enneper" => Ok(Analytic::Enneper),
            "catenoid" => Ok(Analytic::Catenoid),
            "mobius" => Ok(Analytic::Mobius),
            _ => Err(format!(
                "unknown analytic surface {s:?}: expected one of {}",
                Analytic::NAMES.join(", ")
            )),
        }
    }
}

/// An analytic surface as a [`Surface`]: points and Jacobians as tensor expressions of the UVs (so
/// gradients flow to u); no triangles needed.
#[derive(Clone, Copy, Debug)]
pub struct AnalyticSurface(pub Analytic);

impl AnalyticSurface {
    /// Points `[N, 3]` and Jacobians `[N, 3, 2]` in one pass.
    fn eval(&self, uv: &Tensor) -> (Tensor, Tensor) {
        let u = uv.select(1, 0);
        let v = uv.select(1, 1);
        let (p, j): ([Tensor; 3], [[Tensor; 2]; 3]) = match self.0 {
            Analytic::Figure8 => {
                let pi = std::f64::consts::PI;
                let t = (&u + 1.0) * pi;
                let s = (&v + 1.0) * pi;
                let h = &t * 0.5;
                let s2 = &s * 2.0;
                let (hc, hs, sc, ss, s2c, s2s) =
                    (h.cos(), h.sin(), s.cos(), s.sin(), s2.cos(), s2.sin());
                let r = &hc * &ss - &hs * &s2s + 3.0;
                let r_t = (&hs * &ss + &hc * &s2s) * -0.5;
                let r_s = &hc * &sc - &hs * &s2c * 2.0;
                let z_t = (&hc * &ss - &hs * &s2s) * 0.5;
                let z_s = &hs * &sc + &hc * &s2c * 2.0;
                let (tc, ts) = (t.cos(), t.sin());
                (
                    [&r * &tc, &r * &ts, &hs * &ss + &hc * &s2s],
                    [
                        [(&r_t * &tc - &r * &ts) * pi, &r_s * &tc * pi],
                        [(&r_t * &ts + &r * &tc) * pi, &r_s * &ts * pi],
                        [z_t * pi, z_s * pi],
                    ],
                )
            }
            Analytic::Enneper => {
                let (uu, vv) = (&u * &u, &v * &v);
                (
                    [
                        &u * (&vv - &uu / 3.0 + 1.0) / 3.0,
                        -(&v * (&uu - &vv / 3.0 + 1.0)) / 3.0,
                        (&uu - &vv) / 3.0,
                    ],
                    [
                        [(&vv - &uu + 1.0) / 3.0, &u * &v * (2.0 / 3.0)],
                        [&u * &v * (-2.0 / 3.0), -(&uu - &vv + 1.0) / 3.0],
                        [&u * (2.0 / 3.0), &v * (-2.0 / 3.0)],
                    ],
                )
            }
            Analytic::Catenoid => {
                let (ch, sh, uc, us) = (v.cosh(), v.sinh(), u.cos(), u.sin());
                (
                    [&ch * &uc, &ch * &us, v.shallow_clone()],
                    [
                        [-(&ch * &us), &sh * &uc],
                        [&ch * &uc, &sh * &us],
                        [v.zeros_like(), v.ones_like()],
                    ],
                )
            }
            Analytic::Mobius => {
                let (c, s) = ((&u * 1.5).cos(), (&u * 1.5).sin());
                let a = &v * &c * 1.5 + 1.0;
                let a_u = &v * &s * -2.25;
                let a_v = &c * 1.5;
                let (c3, s3) = ((&u * 3.0).cos(), (&u * 3.0).sin());
                (
                    [&a * &c3, &a * &s3, &v * &s * 1.5],
                    [
                        [&a_u * &c3 - &a * &s3 * 3.0, &a_v * &c3],
                        [&a_u * &s3 + &a * &c3 * 3.0, &a_v * &s3],
                        [&v * &c * 2.25, &s * 1.5],
                    ],
                )
            }
        };
        let points = Tensor::stack(&p, 1);
        let rows: Vec<Tensor> = j.iter().map(|r| Tensor::stack(r, 1)).collect();
        (points, Tensor::stack(&rows, 1).to_kind(Kind::Float))
    }
}

impl Surface for AnalyticSurface {
    fn points(&self, u: &Tensor, _tri: &Tensor) -> Tensor {
        self.eval(u).0
    }
    fn jacobians(&self, u: &Tensor, _tri: &Tensor) -> Tensor {
        self.eval(u).1
    }
    fn needs_triangles(&self) -> bool {
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The closed-form Jacobians are the points' derivatives (central differences, f64), and the
    /// tensor expressions agree with the f64 ones.
    #[test]
    fn jacobians_are_the_derivatives_and_tensors_agree() {
        let h = 1e-6;
        let uvs = [
            [0.3, -0.7],
            [-0.9, 0.2],
            [0.55, 0.95],
            [0.0, 0.0],
            [-0.4, -0.4],
        ];
        for kind in [
            Analytic::Figure8,
            Analytic::Enneper,
            Analytic::Catenoid,
            Analytic::Mobius,
        ] {
            for [u, v] in uvs {
                let j = kind.jacobian(u, v);
                let (pu, mu) = (kind.point(u + h, v), kind.point(u - h, v));
                let (pv, mv) = (kind.point(u, v + h), kind.point(u, v - h));
                for r in 0..3 {
                    let du = (pu[r] - mu[r]) / (2.0 * h);
                    let dv = (pv[r] - mv[r]) / (2.0 * h);
                    assert!(
                        (du - j[r][0]).abs() < 1e-6,
                        "{kind:?} ∂{r}/∂u at {u},{v}: {du} vs {}",
                        j[r][0]
                    );
                    assert!(
                        (dv - j[r][1]).abs() < 1e-6,
                        "{kind:?} ∂{r}/∂v at {u},{v}: {dv} vs {}",
                        j[r][1]
                    );
                }
            }
            let flat: Vec<f32> = uvs
                .iter()
                .flat_map(|p| [p[0] as f32, p[1] as f32])
                .collect();
            let t = Tensor::from_slice(&flat).reshape([-1, 2]);
            let s = AnalyticSurface(kind);
            let (p, jt) = s.eval(&t);
            let p: Vec<f32> = p
                .to_kind(Kind::Float)
                .flatten(0, -1)
                .try_into()
                .expect("points");
            let jt: Vec<f32> = jt.flatten(0, -1).try_into().expect("jacobians");
            for (i, [u, v]) in uvs.iter().enumerate() {
                let (q, j) = (kind.point(*u, *v), kind.jacobian(*u, *v));
                for r in 0..3 {
                    assert!((p[3 * i + r] as f64 - q[r]).abs() < 1e-4, "{kind:?} point");
                    for c in 0..2 {
                        assert!(
                            (jt[6 * i + 2 * r + c] as f64 - j[r][c]).abs() < 1e-3,
                            "{kind:?} J"
                        );
                    }
                }
            }
        }
    }
}
