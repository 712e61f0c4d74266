//! The exact piecewise-linear surface: a square parametrization's inverse, f(u) = A_t u + c_t in the UV
//! triangle t containing u. The triangle is located outside autograd (by the caller's point location);
//! the affine map is a tensor op, so gradients flow to u.

use tch::{Device, Kind, Tensor};

use crate::ModelError;

/// A surface over the square: its points and Jacobians for a batch of UVs.
pub trait Surface {
    /// Points `[N, 3]` at `u` `[N, 2]` (differentiable in `u`), given the triangle of each point.
    fn points(&self, u: &Tensor, tri: &Tensor) -> Tensor;
    /// Jacobians `[N, 3, 2]` at `u`, given the triangle of each point.
    fn jacobians(&self, u: &Tensor, tri: &Tensor) -> Tensor;
    /// Unit normals `[N, 3]` at `u`: J_f's columns crossed (outward for a layout that keeps the
    /// mesh's orientation).
    fn normals(&self, u: &Tensor, tri: &Tensor) -> Tensor {
        let j = self.jacobians(u, tri);
        let n = j.select(2, 0).cross(&j.select(2, 1), 1);
        let len = n.norm_scalaropt_dim(2.0, [1], true) + 1e-12;
        n / len
    }
    /// Whether `points` and `jacobians` use the triangles (the caller may skip locating them).
    fn needs_triangles(&self) -> bool {
        true
    }
}

/// The exact piecewise-linear map of a UV layout.
#[derive(Debug)]
pub struct PlSurface {
    /// Per triangle: the 3×2 Jacobian `[F, 3, 2]` and offset `[F, 3]`.
    jac: Tensor,
    offset: Tensor,
    /// Per triangle: the pseudo-inverse (JᵀJ)⁻¹Jᵀ `[F, 2, 3]`, computed in double precision.
    pinv: Tensor,
    pub n_faces: usize,
}

impl PlSurface {
    /// `uv` and `pos` per layout vertex, `faces` over them (counter-clockwise in UV, non-degenerate).
    pub fn new(
        uv: &[[f64; 2]],
        pos: &[[f64; 3]],
        faces: &[[u32; 3]],
        device: Device,
    ) -> Result<Self, ModelError> {
        if uv.len() != pos.len() {
            return Err(ModelError::Shape(format!(
                "{} UVs for {} positions",
                uv.len(),
                pos.len()
            )));
        }
        let mut jac = Vec::with_capacity(faces.len() * 6);
        let mut off = Vec::with_capacity(faces.len() * 3);
        let mut pinv = Vec::with_capacity(faces.len() * 6);
        for f in faces {
            let [i, j, k] = f.map(|v| v as usize);
            if i.max(j).max(k) >= uv.len() {
                return Err(ModelError::Shape(format!(
                    "face {f:?} names a vertex past {}",
                    uv.len()
                )));
            }
            let (e1, e2) = (
                [uv[j][0] - uv[i][0], uv[j][1] - uv[i][1]],
                [uv[k][0] - uv[i][0], uv[k][1] - uv[i][1]],
            );
            let det = e1[0] * e2[1] - e2[0] * e1[1];
            // M = [e1 e2]; M⁻¹ = [[e2y, −e2x], [−e1y, e1x]] / det.
            let minv = [[e2[1] / det, -e2[0] / det], [-e1[1] / det, e1[0] / det]];
            let mut a = [[0.0f64; 2]; 3];
            for r in 0..3 {
                let (d1, d2) = (pos[j][r] - pos[i][r], pos[k][r] - pos[i][r]);
                a[r] = [
                    d1 * minv[0][0] + d2 * minv[1][0],
                    d1 * minv[0][1] + d2 * minv[1][1],
                ];
            }
            for r in 0..3 {
                jac.extend_from_slice(&[a[r][0] as f32, a[r][1] as f32]);
                off.push((pos[i][r] - a[r][0] * uv[i][0] - a[r][1] * uv[i][1]) as f32);
            }
            pinv.extend_from_slice(&pseudo_inverse(&a).map(|x| x as f32));
        }
        let n = faces.len() as i64;
        Ok(PlSurface {
            jac: Tensor::from_slice(&jac)
                .reshape([n, 3, 2])
                .to_device(device),
            offset: Tensor::from_slice(&off).reshape([n, 3]).to_device(device),
            pinv: Tensor::from_slice(&pinv)
                .reshape([n, 2, 3])
                .to_device(device),
            n_faces: faces.len(),
        })
    }
}

impl PlSurface {
    /// The Jacobians of all triangles `[F, 3, 2]`.
    pub fn all_jacobians(&self) -> Tensor {
        self.jac.shallow_clone()
    }

    /// The pseudo-inverses (JᵀJ)⁻¹Jᵀ of all triangles' Jacobians `[F, 2, 3]`.
    pub fn all_jacobian_pinvs(&self) -> Tensor {
        self.pinv.shallow_clone()
    }
}

/// (JᵀJ)⁻¹Jᵀ of a 3×2 Jacobian, row-major 2×3, in double precision. A sliver triangle (real scans
/// and noisy fills have them) makes JᵀJ nearly singular, beyond single precision: JᵀJ is regularised
/// by 1e-8 of its trace, which caps the ratio of the triangle's singular values at 1e-4 and leaves
/// ordinary triangles as they are to far below single precision; a triangle of zero area gets zero.
fn pseudo_inverse(a: &[[f64; 2]; 3]) -> [f64; 6] {
    let (mut g00, mut g01, mut g11) = (0.0, 0.0, 0.0);
    for r in a {
        g00 += r[0] * r[0];
        g01 += r[0] * r[1];
        g11 += r[1] * r[1];
    }
    let eps = 1e-8 * (g00 + g11);
    let (g00, g11) = (g00 + eps, g11 + eps);
    let det = g00 * g11 - g01 * g01;
    if !det.is_finite() || det <= 0.0 {
        return [0.0; 6];
    }
    let inv = [[g11 / det, -g01 / det], [-g01 / det, g00 / det]];
    let mut p = [0.0; 6];
    for k in 0..2 {
        for r in 0..3 {
            p[k * 3 + r] = inv[k][0] * a[r][0] + inv[k][1] * a[r][1];
        }
    }
    p
}

impl Surface for PlSurface {
    fn points(&self, u: &Tensor, tri: &Tensor) -> Tensor {
        let a = self.jac.index_select(0, tri);
        let c = self.offset.index_select(0, tri);
        a.matmul(&u.unsqueeze(-1)).squeeze_dim(-1) + c
    }
    fn jacobians(&self, _u: &Tensor, tri: &Tensor) -> Tensor {
        self.jac.index_select(0, tri)
    }
}

/// Row-major `[N, 2]` float tensor from UVs.
pub fn uv_tensor(uv: &[[f32; 2]], device: Device) -> Tensor {
    Tensor::from_slice(uv.as_flattened())
        .reshape([uv.len() as i64, 2])
        .to_device(device)
}

/// UVs back from an `[N, 2]` tensor.
pub fn uv_vec(t: &Tensor) -> Result<Vec<[f32; 2]>, ModelError> {
    let t = t
        .detach()
        .to_device(Device::Cpu)
        .to_kind(Kind::Float)
        .contiguous();
    let v: Vec<f32> = Vec::<f32>::try_from(t.reshape([-1]))?;
    Ok(v.chunks_exact(2).map(|c| [c[0], c[1]]).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The PL surface's points and their gradient in u against finite differences.
    #[test]
    fn pl_surface_matches_finite_differences() {
        let uv = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]];
        let pos = [
            [0.0, 0.0, 0.0],
            [2.0, 0.5, 0.0],
            [0.0, 1.0, 1.0],
            [2.0, 1.5, 2.0],
        ];
        let s = PlSurface::new(&uv, &pos, &[[0, 1, 2], [1, 3, 2]], Device::Cpu).expect("surface");
        // Corners reproduce the positions exactly.
        let corners = uv_tensor(&[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]], Device::Cpu);
        let p = s.points(&corners, &Tensor::from_slice(&[0i64, 0, 1]));
        let v: Vec<f32> = Vec::<f32>::try_from(p.reshape([-1])).expect("vec");
        assert_eq!(v, vec![0.0, 0.0, 0.0, 2.0, 0.5, 0.0, 2.0, 1.5, 2.0]);
        // Normal of triangle 0: (2, 0.5, 0) × (0, 1, 1) = (0.5, −2, 2), normalised.
        let n = s.normals(&corners, &Tensor::from_slice(&[0i64, 0, 0]));
        let n: Vec<f32> = Vec::<f32>::try_from(n.narrow(0, 0, 1).reshape([-1])).expect("vec");
        let l = (0.25f32 + 4.0 + 4.0).sqrt();
        for (a, b) in n.iter().zip([0.5 / l, -2.0 / l, 2.0 / l]) {
            assert!((a - b).abs() < 1e-6, "normal {n:?}");
        }
        // d points / du by autograd equals the Jacobian and central differences.
        let u0 = [[0.6f32, 0.7]];
        let tri = Tensor::from_slice(&[1i64]);
        let u = uv_tensor(&u0, Device::Cpu).set_requires_grad(true);
        let y = s.points(&u, &tri);
        let j = crate::batch_jacobian(&y, &u).expect("jacobian");
        let jv: Vec<f32> = Vec::<f32>::try_from(j.reshape([-1])).expect("vec");
        let jr: Vec<f32> = Vec::<f32>::try_from(s.jacobians(&u, &tri).reshape([-1])).expect("vec");
        let e = 1e-3f32;
        for k in 0..2 {
            let mut a = u0;
            let mut b = u0;
            a[0][k] += e;
            b[0][k] -= e;
            let pa: Vec<f32> =
                Vec::<f32>::try_from(s.points(&uv_tensor(&a, Device::Cpu), &tri).reshape([-1]))
                    .expect("vec");
            let pb: Vec<f32> =
                Vec::<f32>::try_from(s.points(&uv_tensor(&b, Device::Cpu), &tri).reshape([-1]))
                    .expect("vec");
            for r in 0..3 {
                let fd = (pa[r] - pb[r]) / (2.0 * e);
                assert!(
                    (fd - jv[2 * r + k]).abs() < 1e-3,
                    "row {r} col {k}: fd {fd} autograd {}",
                    jv[2 * r + k]
                );
                assert!((jr[2 * r + k] - jv[2 * r + k]).abs() < 1e-6);
            }
        }
    }

    /// The pseudo-inverse is a left inverse of the Jacobian; a sliver whose JᵀJ is singular in single
    /// precision (the case that stopped scan registrations) still gets a finite one.
    #[test]
    fn jacobian_pseudo_inverses_are_left_inverses_and_finite_on_slivers() {
        let uv = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]];
        let pos = [
            [0.0, 0.0, 0.0],
            [2.0, 0.5, 0.0],
            [0.0, 1.0, 1.0],
            // Nearly on the line through vertices 1 and 2: triangle 1 is a sliver in 3D.
            [-2.0, 1.5, 2.0 + 1e-6],
        ];
        let s = PlSurface::new(&uv, &pos, &[[0, 1, 2], [1, 3, 2]], Device::Cpu).expect("surface");
        let j = s.all_jacobians();
        // In single precision JᵀJ of the sliver is singular (or its inverse worthless).
        let g = j.transpose(1, 2).matmul(&j).narrow(0, 1, 1);
        let det = f64::try_from(g.det().sum(Kind::Double)).expect("det");
        let tr = f64::try_from(g.diagonal(0, 1, 2).sum(Kind::Double)).expect("trace");
        assert!(det.abs() < 1e-9 * tr * tr, "sliver det {det} trace {tr}");
        let p = s.all_jacobian_pinvs();
        let pv: Vec<f32> = Vec::<f32>::try_from(p.reshape([-1])).expect("vec");
        assert!(pv.iter().all(|x| x.is_finite()), "{pv:?}");
        // On the ordinary triangle P J = I.
        let pj = p.narrow(0, 0, 1).matmul(&j.narrow(0, 0, 1));
        let pj: Vec<f32> = Vec::<f32>::try_from(pj.reshape([-1])).expect("vec");
        for (a, b) in pj.iter().zip([1.0f32, 0.0, 0.0, 1.0]) {
            assert!((a - b).abs() < 1e-5, "P J = {pj:?}");
        }
        // On the sliver P J stays bounded (the regularisation caps it): it maps the sliver's long
        // direction back as the identity does.
        let pj = p.narrow(0, 1, 1).matmul(&j.narrow(0, 1, 1));
        let pj: Vec<f32> = Vec::<f32>::try_from(pj.reshape([-1])).expect("vec");
        assert!(
            pj.iter().all(|x| x.abs() <= 1.0 + 1e-3),
            "sliver P J = {pj:?}"
        );
    }
}
