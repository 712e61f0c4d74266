//! Cycle-consistent maps of a collection (thesis §3.2.5.5): one map h_i per member from a hub
//! domain (the first member's square) to member i's square, all trained together. The maps between
//! members are compositions, Ψ_{i→j} ∘ f_i ∘ h_i = f_j ∘ h_j, so Ψ_{j→k} ∘ Ψ_{i→j} = Ψ_{i→k} holds by
//! construction; what the joint training adds is that every pair's distortion is minimised, not only
//! the hub's: at a hub point u, with A_i = J_{f_i ∘ fold ∘ h_i}(u) `[3, 2]` (the hub's own A is J_{f_1}),
//! J_{Ψ_{i→j}} = A_j A_i⁺ on member i's tangent plane (eq. 3.4 through the hub).
//!
//! Each member brings a [`MapProblem`] with the hub as A (its keypoints: the hub's landmarks' UVs and
//! the member's landmark points; no matches), so the per-map terms are the pair map's: keypoints
//! (eq. 3.7), the fold term (eq. 3.6), seam equivariance; plus the symmetric Dirichlet energy of
//! every pair's Ψ (eq. 3.2, scaled to equal areas, capped as in the pair map).

use tch::nn::OptimizerConfig;
use tch::{nn, Kind, Tensor};

use super::map_h::MapH;
use super::problem::{DistilSettings, MapProblem};
use super::terms::*;
use crate::surface::{uv_tensor, Surface};
use crate::ModelError;

/// Training record of a collection.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct CollectionReport {
    pub iterations: usize,
    pub seconds: f64,
    /// Per member map (hub → member i, i ≥ 1): the mean L1 keypoint error at the end.
    pub final_keypoint_error: Vec<f64>,
    /// The mean capped symmetric Dirichlet energy (−4: 0 for an isometry) over all pairs at the
    /// last step.
    pub final_pair_distortion: f64,
    /// (iteration, total loss) every 100 iterations.
    pub losses: Vec<(usize, f64)>,
}

/// Train the maps h_i: hub → member i for `members` (each a [`MapProblem`] whose A is the hub; all
/// share the hub's triangles, pseudo-inverses and seam). `hub` is the hub's surface over its square
/// (its Jacobians at the hub samples) and `scales[i]` √(area(hub)/area(member i)) in the problems'
/// units. `w_pairs` weighs the all-pairs distortion (0: independent landmark maps from the hub).
pub fn distil_collection(
    hub: &dyn Surface,
    members: &[MapProblem],
    scales: &[f64],
    s: &DistilSettings,
    w_pairs: f64,
    progress: &mut dyn FnMut(usize, f64),
) -> Result<(Vec<MapH>, CollectionReport), ModelError> {
    let t0 = std::time::Instant::now();
    let Some(first) = members.first() else {
        return Err(ModelError::Shape("a collection needs two members".into()));
    };
    if scales.len() != members.len() {
        return Err(ModelError::Shape(format!(
            "{} scales for {} members",
            scales.len(),
            members.len()
        )));
    }
    let dev = crate::device();
    let maps: Vec<MapH> = crate::seeded_init(s.seed, || {
        members.iter().map(|_| MapH::new(s, dev)).collect()
    });
    let mut opts = maps
        .iter()
        .map(|h| nn::Adam::default().build(&h.vs, s.lr))
        .collect::<Result<Vec<_>, _>>()?;
    let keypoints: Vec<(Tensor, Tensor)> = members
        .iter()
        .map(|p| {
            let q: Vec<f32> = p.keypoint_q_b.iter().flatten().copied().collect();
            (
                uv_tensor(&p.keypoint_uv_a, dev),
                Tensor::from_slice(&q)
                    .reshape([p.keypoint_q_b.len() as i64, 3])
                    .to_device(dev),
            )
        })
        .collect();
    let cdf = area_cdf(&first.tri_area_a);
    let seam = Seam::new(first, dev);
    let mut rng = s.seed.wrapping_add(0x9E3779B97F4A7C15);
    let mut report = CollectionReport::default();
    for it in 0..s.iterations {
        let lr =
            s.lr * 0.5 * (1.0 + (std::f64::consts::PI * it as f64 / s.iterations as f64).cos());
        for o in &mut opts {
            o.set_lr(lr);
        }
        let (u, _, tri) = sample_a(
            &first.tri_uv_a,
            &cdf,
            s.batch_samples as usize,
            0.0,
            &mut rng,
            dev,
        );
        let mut loss = Tensor::zeros([], (Kind::Float, dev));
        // Every member's A (the hub's is its own surface Jacobian, scale 1).
        let mut jac = vec![(hub.jacobians(&u, &tri), 1.0)];
        for ((h, p), ((ku, kq), &scale)) in
            maps.iter().zip(members).zip(keypoints.iter().zip(scales))
        {
            // This member's points through its h in one pass (see `OnePass`).
            let mut pass = OnePass::default();
            let jac_part = s.jacobian_forward_mode.then(|| pass.add_jacobian(&u));
            let key = (!p.keypoint_uv_a.is_empty()).then(|| pass.add(ku.shallow_clone()));
            let seam_draw = seam.draw(s.batch_seam as usize, &mut rng, &mut pass);
            let out = pass.run(h);
            let (a, det) = match &jac_part {
                Some(part) => composed_from(p, &out, part, dev)?,
                None => composed_jacobian_autograd(h, p, &u)?,
            };
            loss = loss + fold_term(&det) * s.w_fold;
            if let Some(part) = key {
                loss = loss + mean_l1(&f_b_at(p, out.get(&part), dev)?, kq) * s.w_keypoint;
            }
            loss = loss + seam.loss(&seam_draw, &out) * s.w_seam;
            jac.push((a, scale));
        }
        let mut pair_mean = Tensor::zeros([], (Kind::Float, dev));
        if w_pairs > 0.0 {
            let mut n = 0;
            for i in 0..jac.len() {
                let inv = pinv32(&jac[i].0);
                for j in i + 1..jac.len() {
                    // Ψ_{i→j} = A_j A_i⁺, with both members brought to the hub's area.
                    let m = jac[j].0.matmul(&inv) * (jac[j].1 / jac[i].1);
                    pair_mean =
                        pair_mean + distortion_of(s.distortion_energy, &m).mean(Kind::Float);
                    n += 1;
                }
            }
            pair_mean = pair_mean / n.max(1) as f64;
            loss = loss + &pair_mean * w_pairs;
        }
        for o in &mut opts {
            o.zero_grad();
        }
        loss.backward();
        for o in &mut opts {
            o.step();
        }
        if it % 50 == 0 || it + 1 == s.iterations {
            let l = loss.double_value(&[]);
            if it % 100 == 0 {
                report.losses.push((it, l));
            }
            report.final_pair_distortion = pair_mean.double_value(&[]);
            progress(it, l);
        }
    }
    {
        let _g = tch::no_grad_guard();
        for ((h, p), (ku, kq)) in maps.iter().zip(members).zip(&keypoints) {
            report
                .final_keypoint_error
                .push(if p.keypoint_uv_a.is_empty() {
                    0.0
                } else {
                    keypoint_error(h, p, ku, kq)?.double_value(&[])
                });
        }
    }
    report.iterations = s.iterations;
    report.seconds = t0.elapsed().as_secs_f64();
    Ok((maps, report))
}
