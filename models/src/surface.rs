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
        }
        let n = faces.len() as i64;
        Ok(PlSurface {
            jac: Tensor::from_slice(&jac)
                .reshape([n, 3, 2])
                .to_device(device),
            offset: Tensor::from_slice(&off).reshape([n, 3]).to_device(device),
            n_faces: faces.len(),
        })
    }
}

impl PlSurface {
    /// The Jacobians of all triangles `[F, 3, 2]`.
    pub fn all_jacobians(&self) -> Tensor {
        self.jac.shallow_clone()
    }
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
    let flat: Vec<f32> = uv.iter().flatten().copied().collect();
    Tensor::from_slice(&flat)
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
}
