//! The inter-surface map h: square → square, distilled from fuzzy matches (thesis §4.2.7–4.2.9).
//!
//! h(x) = MLP(x) + x, a residual Softplus MLP with its last layer zero-initialised, so h starts as the
//! identity: both layouts put corresponding cones on the same corners (root (1,1) and (−1,−1), a at
//! (−1,1), c at (1,−1)), so the rotation R of the thesis is the identity here. Outputs that leave the
//! square are folded back by the quarter turns about a and c (the sphere's seamless structure).
//!
//! Loss (eq. 4.10, reference weights as defaults): L1 of f_B(h(u_A)) − q_B over a batch of matches;
//! fold penalty on det J_h; cones ‖h(corner) − corner‖²; seam equivariance ‖R h(p) − h(R p)‖² over
//! boundary points of A; smoothness ‖J_Ψ(p) − J_Ψ(p')‖² of Ψ = f_B ∘ h ∘ f_A⁻¹ between nearby points.
//! At fixed fractions of training the worst 20% of the remaining matches are dropped and the match
//! weight raised (×1.42).

mod collection;
mod map_h;
mod onto;
mod problem;
mod terms;

use tch::nn::OptimizerConfig;
use tch::{nn, Device, Kind, Tensor};

use crate::surface::uv_tensor;
use crate::ModelError;

pub use collection::{distil_collection, CollectionReport};
pub use map_h::{fold, MapH};
pub use onto::{fit_onto, OntoH, OntoProblem, OntoReport, OntoSettings};
pub use problem::{DistilReport, DistilSettings, MapProblem, CORNERS};
use terms::*;

/// Distil h. `progress(iteration, loss)` is called every 50 iterations.
pub fn distil(
    p: &MapProblem,
    s: &DistilSettings,
    progress: &mut dyn FnMut(usize, f64),
) -> Result<(MapH, DistilReport), ModelError> {
    distil_from(p, s, None, progress)
}

/// [`distil`] started from the weights of `start` (a map of the same width and depth) instead of the
/// identity: a second, shorter distillation from new matches (the geometric refinement).
pub fn distil_from(
    p: &MapProblem,
    s: &DistilSettings,
    start: Option<&MapH>,
    progress: &mut dyn FnMut(usize, f64),
) -> Result<(MapH, DistilReport), ModelError> {
    let t0 = std::time::Instant::now();
    let dev = crate::device();
    let mut h = crate::seeded_init(s.seed, || MapH::new(s, dev));
    if let Some(h0) = start {
        h.vs.copy(&h0.vs)?;
    }
    let h = h;
    let mut opt = nn::Adam::default().build(&h.vs, s.lr)?;
    let n_matches = p.match_uv_a.len();
    if n_matches == 0 && p.keypoint_uv_a.is_empty() {
        return Err(ModelError::Shape(
            "no matches or keypoints to distil the map from".into(),
        ));
    }
    let all_uv = uv_tensor(&p.match_uv_a, dev);
    let q_flat: Vec<f32> = p.match_q_b.iter().flatten().copied().collect();
    let all_q = Tensor::from_slice(&q_flat)
        .reshape([n_matches as i64, 3])
        .to_device(dev);
    let keypoints = (!p.keypoint_uv_a.is_empty()).then(|| {
        let q: Vec<f32> = p.keypoint_q_b.iter().flatten().copied().collect();
        (
            uv_tensor(&p.keypoint_uv_a, dev),
            Tensor::from_slice(&q)
                .reshape([p.keypoint_q_b.len() as i64, 3])
                .to_device(dev),
        )
    });
    let mut active: Vec<i64> = (0..n_matches as i64).collect();
    let mut w_match = s.w_match;
    let cdf = area_cdf(&p.tri_area_a);
    let corners = uv_tensor(&CORNERS, dev);
    let pinv_a = &p.pinv_a;
    let seam = Seam::new(p, dev);
    let mut filter_steps: Vec<usize> = s
        .filter_at
        .iter()
        .map(|f| (f * s.iterations as f64) as usize)
        .collect();
    filter_steps.sort_unstable();
    let mut rng = s.seed.wrapping_add(0x9E3779B97F4A7C15);
    let mut report = DistilReport {
        matches_in: n_matches,
        ..Default::default()
    };
    for it in 0..s.iterations {
        if filter_steps.first() == Some(&it) && n_matches > 0 {
            filter_steps.remove(0);
            let _g = tch::no_grad_guard();
            let idx = Tensor::from_slice(&active).to_device(dev);
            let fb = f_b_of_h(&h, p, &all_uv.index_select(0, &idx))?;
            let err = (fb - all_q.index_select(0, &idx)).abs().sum_dim_intlist(
                [1i64].as_slice(),
                false,
                Kind::Float,
            );
            let err: Vec<f32> = Vec::<f32>::try_from(err.to_device(Device::Cpu).contiguous())?;
            let mut order: Vec<usize> = (0..active.len()).collect();
            order.sort_by(|&x, &y| err[x].total_cmp(&err[y]));
            let keep = ((1.0 - s.filter_drop) * active.len() as f64).ceil() as usize;
            let mut kept: Vec<i64> = order[..keep.max(1)].iter().map(|&i| active[i]).collect();
            kept.sort_unstable();
            active = kept;
            w_match *= s.filter_boost;
        }
        // Cosine learning-rate schedule.
        let lr =
            s.lr * 0.5 * (1.0 + (std::f64::consts::PI * it as f64 / s.iterations as f64).cos());
        opt.set_lr(lr);
        // Draw the step's points (in the seeded stream's order: matches, samples of A, seam), then
        // send them all through h in one pass.
        let forward = s.jacobian_forward_mode;
        let mut pass = OnePass::default();
        let match_part = (n_matches > 0).then(|| {
            let sel: Vec<i64> = pick_indices(s.batch_matches as usize, active.len(), &mut rng)
                .into_iter()
                .map(|i| active[i as usize])
                .collect();
            let idx = Tensor::from_slice(&sel).to_device(dev);
            (pass.add(all_uv.index_select(0, &idx)), idx)
        });
        // Fold and smoothness on area-sampled points of A.
        let (u, u_nb, tri_a) = sample_a(
            &p.tri_uv_a,
            &cdf,
            s.batch_samples as usize,
            s.smooth_eps,
            &mut rng,
            dev,
        );
        let smooth = s.w_smooth > 0.0;
        let jac_u = forward.then(|| pass.add_jacobian(&u));
        let jac_nb = (forward && smooth).then(|| pass.add_jacobian(&u_nb));
        let key_part = keypoints
            .as_ref()
            .map(|(ku, kq)| (pass.add(ku.shallow_clone()), kq));
        let cone_part = (s.w_cone > 0.0).then(|| pass.add(corners.shallow_clone()));
        let seam_draw = seam.draw(s.batch_seam as usize, &mut rng, &mut pass);
        let out = pass.run(&h);
        let l_match = match &match_part {
            Some((part, idx)) => {
                mean_l1(&f_b_at(p, out.get(part), dev)?, &all_q.index_select(0, idx))
            }
            None => Tensor::zeros([], (Kind::Float, dev)),
        };
        let psi = |part: &Option<JacobianPart>, at: &Tensor| -> Result<_, ModelError> {
            let (c, det) = match part {
                Some(part) => composed_from(p, &out, part, dev)?,
                None => composed_jacobian_autograd(&h, p, at)?,
            };
            Ok((psi_of(&c, pinv_a, &tri_a), det))
        };
        let (jp, det) = psi(&jac_u, &u)?;
        let l_fold = fold_term(&det);
        let mut loss = &l_match * w_match + &l_fold * s.w_fold;
        if s.w_dirichlet > 0.0 {
            let e = distortion_of(s.distortion_energy, &(&jp * p.jacobian_scale));
            loss = loss + e.mean(Kind::Float) * s.w_dirichlet;
        }
        if smooth {
            let (jq, _) = psi(&jac_nb, &u_nb)?;
            let l_smooth = (jp - jq)
                .square()
                .sum_dim_intlist([1i64, 2].as_slice(), false, Kind::Float)
                .mean(Kind::Float);
            loss = loss + l_smooth * s.w_smooth;
        }
        // Keypoints: all of them, every step (eq. 3.7, as L1 like the matches).
        if let Some((part, kq)) = key_part {
            loss = loss + mean_l1(&f_b_at(p, out.get(&part), dev)?, kq) * s.w_keypoint;
        }
        // Cones: corners stay corners (exact by construction: a check, off by default).
        if let Some(part) = cone_part {
            let l_cone = (out.get(&part) - &corners).square().sum(Kind::Float);
            loss = loss + l_cone * s.w_cone;
        }
        // Seam equivariance: h(R p) = R h(p) for the quarter turns about a and c.
        loss = loss + seam.loss(&seam_draw, &out) * s.w_seam;
        opt.zero_grad();
        loss.backward();
        opt.step();
        if it % 50 == 0 || it + 1 == s.iterations {
            let l = loss.double_value(&[]);
            if it % 100 == 0 {
                report.losses.push((it, l));
            }
            progress(it, l);
        }
    }
    if n_matches > 0 {
        let _g = tch::no_grad_guard();
        let idx = Tensor::from_slice(&active).to_device(dev);
        let fb = f_b_of_h(&h, p, &all_uv.index_select(0, &idx))?;
        report.final_match_error = mean_l1(&fb, &all_q.index_select(0, &idx)).double_value(&[]);
    }
    {
        let _g = tch::no_grad_guard();
        if let Some((ku, kq)) = &keypoints {
            report.final_keypoint_error = keypoint_error(&h, p, ku, kq)?.double_value(&[]);
        }
    }
    report.iterations = s.iterations;
    report.matches_kept = active.len();
    report.kept = active.iter().map(|&i| i as u32).collect();
    report.seconds = t0.elapsed().as_secs_f64();
    Ok((h, report))
}

#[cfg(test)]
mod tests {
    use super::map_h::jacobian_fd;
    use super::*;
    use crate::batch_jacobian;

    fn v(t: &Tensor) -> Vec<f32> {
        Vec::<f32>::try_from(t.reshape([-1])).expect("vec")
    }

    /// Folding: a point just past each side comes back next to the paired side, and the fold is a
    /// rotation (distances between nearby points are kept).
    #[test]
    fn fold_pairs_the_sides_by_quarter_turns() {
        let e = 0.01f32;
        let cases = [
            ([0.3, 1.0 + e], [-1.0 + e, -0.3]), // top → left (about a)
            ([-1.0 - e, 0.4], [-0.4, 1.0 - e]), // left → top
            ([0.2, -1.0 - e], [1.0 - e, -0.2]), // bottom → right (about c)
            ([1.0 + e, -0.5], [0.5, -1.0 + e]), // right → bottom
            ([0.1, 0.2], [0.1, 0.2]),           // inside: unchanged
        ];
        for (p, q) in cases {
            let got = v(&fold(&uv_tensor(&[p], Device::Cpu)));
            assert!(
                (got[0] - q[0]).abs() < 1e-6 && (got[1] - q[1]).abs() < 1e-6,
                "{p:?} → {got:?}, expected {q:?}"
            );
        }
    }

    /// The symmetric Dirichlet energy: 0 for a rotation between tangent planes, 4.5 for a uniform
    /// scale by 2 (σ² = 4, 4, ¼, ¼), 0.25·(…) by the closed form for a stretch.
    #[test]
    fn symmetric_dirichlet_of_known_maps() {
        let (c, s) = (0.6f32, 0.8f32);
        let maps: [[f32; 9]; 3] = [
            // Rotation by θ in the xy plane (the normal z maps to 0).
            [c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 0.0],
            [2.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 0.0],
            // Stretch: σ = 3, 1 → 9 + 1 + 1/9 + 1 − 4.
            [0.0, 3.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0],
        ];
        let want = [0.0, 4.5, 9.0 + 1.0 + 1.0 / 9.0 + 1.0 - 4.0];
        for (m, w) in maps.iter().zip(want) {
            let t = Tensor::from_slice(m).reshape([1, 3, 3]);
            let e = v(&symmetric_dirichlet(&t))[0];
            assert!((e - w as f32).abs() < 1e-5, "{m:?}: {e} vs {w}");
            // Conformal: 0 for the rotation and the uniform scale; the stretch 2 − 10²/(10² − 2·9).
            let c = v(&conformal_distortion(&t))[0];
            let want_c = if w < 5.0 { 0.0 } else { 2.0 - 100.0 / 82.0 };
            assert!(
                (c - want_c as f32).abs() < 1e-5,
                "{m:?}: conformal {c} vs {want_c}"
            );
            // MIPS: the same zeros; the stretch (3 + 1/3)/2 − 1.
            let mi = v(&mips_distortion(&t))[0];
            let want_m = if w < 5.0 {
                0.0
            } else {
                (3.0 + 1.0 / 3.0) / 2.0 - 1.0
            };
            assert!(
                (mi - want_m as f32).abs() < 1e-5,
                "{m:?}: MIPS {mi} vs {want_m}"
            );
        }
    }

    /// Central-difference Jacobian of h against autograd; the weights survive their byte form.
    #[test]
    fn finite_difference_jacobian_matches_autograd() {
        let h = MapH::new(
            &DistilSettings {
                width: 16,
                blocks: 2,
                ..Default::default()
            },
            Device::Cpu,
        );
        // Deterministic, non-trivial weights (no global RNG: tests run side by side).
        tch::no_grad(|| {
            let mut vars: Vec<(String, Tensor)> = h.vs.variables().into_iter().collect();
            vars.sort_by(|a, b| a.0.cmp(&b.0));
            for (k, (_, mut t)) in vars.into_iter().enumerate() {
                let n = t.numel() as i64;
                let w = ((Tensor::arange(n, (Kind::Float, Device::Cpu)) * 0.7 + k as f64).sin()
                    * 0.3)
                    .reshape(t.size());
                t.copy_(&w);
            }
        });
        // The weights round-trip through their byte form (what DIR/map_h.pt holds).
        let s = DistilSettings {
            width: 16,
            blocks: 2,
            ..Default::default()
        };
        let back = MapH::from_bytes(&h.to_bytes().expect("bytes"), &s, Device::Cpu).expect("load");
        let pts = [[0.1f32, -0.4], [0.9, 0.95], [-0.3, 0.6]];
        assert_eq!(h.map(&pts).expect("map"), back.map(&pts).expect("map"));
        let u = uv_tensor(&[[0.1, -0.4], [0.7, 0.2]], Device::Cpu).set_requires_grad(true);
        let exact = v(&batch_jacobian(&h.raw(&u), &u).expect("jacobian"));
        let fd = v(&jacobian_fd(&h, &u.detach()));
        // Central differences at step 1e-3 in f32: round-off ~1e-4, truncation ~1e-6 times the third derivative.
        for (a, b) in exact.iter().zip(&fd) {
            assert!(
                (a - b).abs() < 2e-3 * a.abs().max(1.0),
                "autograd {exact:?} vs differences {fd:?}"
            );
        }
        // Forward mode (the training step's Jacobian) is exact: at the first rows of a batch whose
        // other rows (here a corner and an inner point) get values only, equal to `raw`'s.
        let more = uv_tensor(
            &[[0.1, -0.4], [0.7, 0.2], [1.0, -1.0], [-0.5, 0.3]],
            Device::Cpu,
        );
        let (values, jac) = h.raw_with_jacobian(&more, 2);
        assert_eq!(jac.size(), [2, 2, 2]);
        let forward = v(&jac);
        for (a, b) in exact.iter().zip(&forward) {
            assert!(
                (a - b).abs() < 1e-5 * a.abs().max(1.0),
                "autograd {exact:?} vs forward mode {forward:?}"
            );
        }
        let plain = v(&h.raw(&more));
        for (a, b) in plain.iter().zip(&v(&values)) {
            assert!((a - b).abs() < 1e-6, "raw {plain:?} vs {values:?}");
        }
    }
}

#[cfg(test)]
mod fit_tests {
    use super::*;
    use crate::surface::PlSurface;

    /// On the flat square (f_B(u) = (u, 0)), matches that ask for a smooth displacement are fitted.
    #[test]
    fn fits_a_smooth_displacement_on_the_flat_square() {
        let uv = [[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]];
        let pos = uv.map(|u| [u[0], u[1], 0.0]);
        let faces = [[0u32, 1, 2], [0, 2, 3]];
        let surf = PlSurface::new(&uv, &pos, &faces, Device::Cpu).expect("surface");
        let locate = |u: &[[f32; 2]]| -> Vec<i64> {
            u.iter().map(|p| if p[0] >= p[1] { 0 } else { 1 }).collect()
        };
        let mut rng = 1u64;
        let mut next =
            || ((lcg_next(&mut rng) >> 11) as f64 / (1u64 << 53) as f64) as f32 * 1.6 - 0.8;
        let pts: Vec<[f32; 2]> = (0..2000).map(|_| [next(), next()]).collect();
        let target = |p: [f32; 2]| {
            [
                p[0] + 0.1 * (1.0 - p[0] * p[0]) * (1.0 - p[1] * p[1]),
                p[1],
                0.0,
            ]
        };
        let problem = MapProblem {
            surface_b: &surf,
            locate_b: &locate,
            pinv_a: surf.all_jacobian_pinvs(),
            tri_uv_a: faces
                .iter()
                .map(|f| f.map(|v| [uv[v as usize][0] as f32, uv[v as usize][1] as f32]))
                .collect(),
            tri_area_a: vec![2.0, 2.0],
            match_uv_a: pts.clone(),
            match_q_b: pts.iter().map(|&p| target(p)).collect(),
            jacobian_scale: 1.0,
            keypoint_uv_a: vec![],
            keypoint_q_b: vec![],
            seam_a: vec![],
        };
        let s = DistilSettings {
            iterations: 400,
            filter_at: vec![],
            ..Default::default()
        };
        let (h, r) = distil(&problem, &s, &mut |_, _| {}).expect("distil");
        let start: f64 = pts
            .iter()
            .map(|&p| (target(p)[0] - p[0]).abs() as f64)
            .sum::<f64>()
            / pts.len() as f64;
        assert!(
            r.final_match_error < start / 5.0,
            "match error {} from {start}",
            r.final_match_error
        );
        let m = h.map(&[[0.0, 0.0]]).expect("map");
        assert!(
            (m[0][0] - 0.1).abs() < 0.02 && m[0][1].abs() < 0.02,
            "h(0) = {:?}",
            m[0]
        );
    }
}
