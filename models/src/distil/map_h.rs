//! The map h itself: a residual MLP on the square whose outputs are folded back by the quarter
//! turns about the cones; evaluation, Jacobian determinants, inversion by Newton, weights on disk.

use tch::nn::Module;
use tch::{nn, Device, Kind, Tensor};

use crate::surface::{uv_tensor, uv_vec};
use crate::{batch_jacobian, ModelError, ResMlp};

use super::problem::*;

/// The fitted map.
pub struct MapH {
    pub(super) vs: nn::VarStore,
    mlp: ResMlp,
}

/// Quarter turns that bring points outside the square back in (vectorised; differentiable).
pub fn fold(y: &Tensor) -> Tensor {
    let mut y = y.shallow_clone();
    for _ in 0..4 {
        let x0 = y.select(1, 0);
        let x1 = y.select(1, 1);
        // Top (y > 1): clockwise about a = (−1, 1): (x, y) → (y − 2, −x).
        let top = Tensor::stack(&[&x1 - 2.0, -&x0], 1);
        let y_top = y.where_self(&x1.le(1.0).unsqueeze(1), &top);
        let (x0, x1) = (y_top.select(1, 0), y_top.select(1, 1));
        // Left (x < −1): counter-clockwise about a: (x, y) → (−y, x + 2).
        let left = Tensor::stack(&[-&x1, &x0 + 2.0], 1);
        let y_left = y_top.where_self(&x0.ge(-1.0).unsqueeze(1), &left);
        let (x0, x1) = (y_left.select(1, 0), y_left.select(1, 1));
        // Bottom (y < −1): clockwise about c = (1, −1): (x, y) → (y + 2, −x).
        let bottom = Tensor::stack(&[&x1 + 2.0, -&x0], 1);
        let y_bottom = y_left.where_self(&x1.ge(-1.0).unsqueeze(1), &bottom);
        let (x0, x1) = (y_bottom.select(1, 0), y_bottom.select(1, 1));
        // Right (x > 1): counter-clockwise about c: (x, y) → (−y, x − 2).
        let right = Tensor::stack(&[-&x1, &x0 - 2.0], 1);
        y = y_bottom.where_self(&x0.le(1.0).unsqueeze(1), &right);
    }
    y.clamp(-1.0, 1.0)
}

/// The clockwise quarter turn about corner `c` (1 = a, 3 = c) of points `[N, 2]`.
pub(super) fn rotate_cw(p: &Tensor, centre: &Tensor) -> Tensor {
    let d = p - centre;
    Tensor::stack(&[d.select(1, 1), -d.select(1, 0)], 1) + centre
}

impl MapH {
    pub fn new(s: &DistilSettings, device: Device) -> Self {
        let (vs, mlp) = crate::residual_map_2d(s.width, s.blocks, device);
        MapH { vs, mlp }
    }

    pub fn device(&self) -> Device {
        self.vs.device()
    }

    /// h before folding: x + φ(x)·MLP(x), where φ = Π_k |x − c_k|² / 16 vanishes at the four corners,
    /// so the cones map to the cones exactly (a penalty at the reference's weight 1e6 dominates Adam's
    /// step sizes and all but stops the match term: measured on a bent blob, mean error 0.070 vs 0.025).
    pub fn raw(&self, x: &Tensor) -> Tensor {
        let (_, phi) = corner_factors(x);
        self.mlp.forward(x) * (phi / 16.0).unsqueeze(1) + x
    }

    /// [`MapH::raw`] at `x` `[N, 2]`, and J_h `[nj, 2 (output), 2 (input)]` at its first `nj`
    /// rows (forward mode, [`ResMlp::forward_with_jacobian`]): J = I + (MLP ⊗ ∇φ + φ J_MLP) / 16.
    pub fn raw_with_jacobian(&self, x: &Tensor, nj: i64) -> (Tensor, Tensor) {
        let (d, phi) = corner_factors(x);
        let (m, jm) = self.mlp.forward_with_jacobian(x, nj);
        let raw = &m * (&phi / 16.0).unsqueeze(1) + x;
        // ∇φ = Σ_k 2 (x − c_k) Π_{j≠k} d_j at the Jacobian rows.
        let d: Vec<Tensor> = d.iter().map(|t| t.narrow(0, 0, nj)).collect();
        let xj = x.narrow(0, 0, nj);
        let mut grad = Tensor::zeros([nj, 2], (Kind::Float, x.device()));
        for (k, c) in CORNERS.iter().enumerate() {
            let o: Vec<usize> = (0..4).filter(|&j| j != k).collect();
            let others = &d[o[0]] * &d[o[1]] * &d[o[2]];
            let at = Tensor::from_slice(c).to_device(x.device());
            grad = grad + (&xj - at) * 2.0 * others.unsqueeze(1);
        }
        let eye = Tensor::eye(2, (Kind::Float, x.device())).unsqueeze(0);
        let j = eye
            + (m.narrow(0, 0, nj).unsqueeze(2) * grad.unsqueeze(1)
                + phi.narrow(0, 0, nj).view([-1, 1, 1]) * jm)
                / 16.0;
        (raw, j)
    }

    /// det J_h at each point (central differences), for plain arrays.
    pub fn jacobian_dets(&self, uv: &[[f32; 2]]) -> Result<Vec<f32>, ModelError> {
        let _g = tch::no_grad_guard();
        let mut out = Vec::with_capacity(uv.len());
        for chunk in uv.chunks(65536) {
            let j = jacobian_fd(self, &uv_tensor(chunk, self.device()));
            let det = j.select(1, 0).select(1, 0) * j.select(1, 1).select(1, 1)
                - j.select(1, 0).select(1, 1) * j.select(1, 1).select(1, 0);
            out.extend(Vec::<f32>::try_from(
                det.to_device(Device::Cpu).contiguous(),
            )?);
        }
        Ok(out)
    }

    /// h folded into the square, for plain arrays.
    pub fn map(&self, uv: &[[f32; 2]]) -> Result<Vec<[f32; 2]>, ModelError> {
        let _g = tch::no_grad_guard();
        let mut out = Vec::with_capacity(uv.len());
        for chunk in uv.chunks(65536) {
            out.extend(uv_vec(&fold(&self.raw(&uv_tensor(chunk, self.device()))))?);
        }
        Ok(out)
    }

    /// h's inverse at `targets` (UVs of B) by Newton's method, started from `start` (UVs of A).
    /// Newton runs on the unfolded h: the target is first moved by the symmetry (quarter and half
    /// turns about a and c) that brings it nearest to h(start), so points across a seam converge too.
    /// Returns the UVs on A and the residual |fold(h(x)) − target| per point.
    pub fn invert(
        &self,
        targets: &[[f32; 2]],
        start: &[[f32; 2]],
        iterations: usize,
    ) -> Result<(Vec<[f32; 2]>, Vec<f32>), ModelError> {
        let dev = self.device();
        let t = uv_tensor(targets, dev);
        let mut x = uv_tensor(start, dev);
        let goal = {
            let _g = tch::no_grad_guard();
            let r0 = self.raw(&x);
            let ca = Tensor::from_slice(&CORNERS[1]).to_device(dev);
            let cc = Tensor::from_slice(&CORNERS[3]).to_device(dev);
            let mut cands = vec![t.shallow_clone()];
            for c in [&ca, &cc] {
                let mut q = t.shallow_clone();
                for _ in 0..3 {
                    q = rotate_cw(&q, c);
                    cands.push(q.shallow_clone());
                }
            }
            let stack = Tensor::stack(&cands, 0); // [K, N, 2]
            let d = (&stack - r0.unsqueeze(0)).square().sum_dim_intlist(
                [2i64].as_slice(),
                false,
                Kind::Float,
            ); // [K, N]
            let best = d.argmin(0, false); // [N]
            stack
                .gather(0, &best.view([1, -1, 1]).expand([1, -1, 2], false), false)
                .squeeze_dim(0)
        };
        for _ in 0..iterations {
            let xg = x.detach().set_requires_grad(true);
            let y = self.raw(&xg);
            let j = batch_jacobian(&y, &xg)?.detach(); // [N, 2, 2]
            let r = y.detach() - &goal;
            let (a, b, c, d) = (
                j.select(1, 0).select(1, 0),
                j.select(1, 0).select(1, 1),
                j.select(1, 1).select(1, 0),
                j.select(1, 1).select(1, 1),
            );
            let det = &a * &d - &b * &c;
            let det = det.where_self(&det.abs().ge(1e-8), &Tensor::full_like(&det, 1e-8));
            let (r0, r1) = (r.select(1, 0), r.select(1, 1));
            let dx0 = (&d * &r0 - &b * &r1) / &det;
            let dx1 = (-&c * &r0 + &a * &r1) / &det;
            x = (xg.detach() - Tensor::stack(&[dx0, dx1], 1)).clamp(-1.0, 1.0);
        }
        let _g = tch::no_grad_guard();
        let res = (fold(&self.raw(&x)) - &t).norm_scalaropt_dim(2.0, [1], false);
        let res: Vec<f32> = Vec::<f32>::try_from(res.to_device(Device::Cpu).contiguous())?;
        Ok((uv_vec(&x)?, res))
    }

    /// The weights in libtorch's stream format (what `DIR/map_h.pt` holds; the architecture is
    /// given by the settings).
    pub fn to_bytes(&self) -> Result<Vec<u8>, ModelError> {
        crate::weights_to_bytes(&self.vs)
    }

    /// A map with these settings and the weights from [`Self::to_bytes`].
    pub fn from_bytes(
        bytes: &[u8],
        s: &DistilSettings,
        device: Device,
    ) -> Result<Self, ModelError> {
        let mut h = MapH::new(s, device);
        crate::weights_from_bytes(&mut h.vs, bytes)?;
        Ok(h)
    }
}

/// The squared distances `[N]` of points `x` `[N, 2]` to the four corners, and their product φ.
fn corner_factors(x: &Tensor) -> (Vec<Tensor>, Tensor) {
    let mut phi = Tensor::ones([x.size()[0]], (Kind::Float, x.device()));
    let mut d = Vec::with_capacity(4);
    for c in CORNERS {
        let dk = (x.select(1, 0) - c[0] as f64).square() + (x.select(1, 1) - c[1] as f64).square();
        phi = phi * &dk;
        d.push(dk);
    }
    (d, phi)
}

/// J_h at `u` `[N, 2, 2]` by central differences of h (step 1e-3): differentiable in the weights with
/// one backward pass, where the autograd Jacobian (`create_graph`) needs a double backward — measured
/// 1.5× faster per training step (300 steps on a SMAL pair, 2 cores: 5.0 s vs 7.6 s).
pub(super) fn jacobian_fd(h: &MapH, u: &Tensor) -> Tensor {
    crate::central_jacobian(|x| h.raw(x), u) // [N, 2 (output), 2 (input)]
}
