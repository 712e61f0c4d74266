//! The matching stage with the real default model: alignment about the up axis and self-matches.

use semmap::matching::{fuzzy_matches, MatchSettings};
use semmap::mesh::correspondence::{load as load_matches, save as save_matches};
use semmap::mesh::UpAxis;
use semmap::mesh::{load_mesh, Mesh, SurfacePoint};
use semmap::orient::align;
use semmap::orient::Up;
use semmap_onnx::{default_model_path, ModelSpec, Vit};
use semmap_render::{rot_y, RenderSettings};
use semmap_tests::{repo_root, shared};

fn vit() -> Vit {
    let p = default_model_path().expect("default model");
    Vit::load(&p, ModelSpec::dinov2_default(), 0).expect("load ViT")
}

fn rotated(m: &Mesh, deg: f32) -> Mesh {
    let mut c = m.clone();
    semmap::rotate_mesh(&mut c, &rot_y(deg));
    c
}

/// A copy with vertices and faces in a different (seeded) order, and the map old → new vertex index.
fn shuffled(m: &Mesh, seed: u64) -> (Mesh, Vec<u32>) {
    let n = m.vertices.len();
    let mut perm: Vec<u32> = (0..n as u32).collect();
    let mut s = seed;
    for i in (1..n).rev() {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        perm.swap(i, (s >> 33) as usize % (i + 1));
    }
    let mut v = vec![[0.0; 3]; n];
    for (old, &new) in perm.iter().enumerate() {
        v[new as usize] = m.vertices[old];
    }
    let mut f: Vec<[u32; 3]> = m
        .faces
        .iter()
        .map(|f| f.map(|i| perm[i as usize]))
        .collect();
    f.reverse();
    (Mesh::new(v, f), perm)
}

/// The test shapes stand upright (+y): the up-axis search is tested on its own below.
fn upright() -> semmap::orient::UpChoice {
    semmap::orient::UpChoice {
        a: Some(Up::Axis(UpAxis::PosY)),
        b: Some(Up::Axis(UpAxis::PosY)),
        ..Default::default()
    }
}

fn settings() -> MatchSettings {
    MatchSettings {
        render: RenderSettings {
            size: 224,
            ..Default::default()
        },
        views: (4, 2),
        ..Default::default()
    }
}

fn check_alignment(vit: &mut Vit, m: &Mesh, name: &str) {
    // The shift search itself (the refinement finer than 30° is measured by `semmap bench align`).
    let s = MatchSettings {
        refine_degrees: vec![],
        ..settings()
    };
    let (copy, _) = shuffled(m, 3);
    for k in 0..12usize {
        // B = A rotated by −(k·30° + 7°): the alignment must rotate B back by ≈ k·30°.
        let b = rotated(&copy, -(k as f32 * 30.0 + 7.0));
        let al = align(vit, m, &b, &s).expect("align");
        eprintln!("{name} k={k}: shift {} margin {:.2}", al.shift, al.margin);
        assert_eq!(al.shift, k, "{name}: scores {:?}", al.scores);
    }
}

/// The alignment's mirror-averaged descriptors (`align_mirror`) are what they claim:
/// a view's mirror image gets the view's descriptors and saliency mirrored left to right, patch for
/// patch, and a lopsided view's own differ from its mirror's at the same patch (so the average is
/// not the identity, and not a mirror of the wrong axis).
#[test]
fn mirror_averaged_descriptors_mirror_with_the_image() {
    use semmap::features::{features, mirror_averaged};
    use semmap_onnx::Purpose;
    let mut vit = vit();
    let spot = load_mesh(&repo_root().join("examples/spot.obj"))
        .expect("spot")
        .0;
    let ren = semmap::renders::renderer(
        &spot,
        RenderSettings {
            size: 224,
            ..Default::default()
        },
    )
    .expect("renderer");
    // Spot from the side (head to one side) and three-quarters.
    let views = semmap::orient::ring_views(12, &[0.0]);
    let shown = ren.render_all(&[views[3], views[1]], |_| {});
    // Each render's left–right mirror image (only the pixels: the ViT reads no more).
    let mirrored: Vec<_> = shown
        .iter()
        .map(|v| {
            let mut m = v.clone();
            m.rgb
                .chunks_mut(v.gbuffer.size as usize)
                .for_each(|row| row.reverse());
            m
        })
        .collect();
    let f = mirror_averaged(
        &mut vit,
        &shown.iter().collect::<Vec<_>>(),
        Purpose::Alignment,
        2,
    )
    .expect("features");
    let g = mirror_averaged(
        &mut vit,
        &mirrored.iter().collect::<Vec<_>>(),
        Purpose::Alignment,
        2,
    )
    .expect("features");
    let own = features(
        &mut vit,
        &shown.iter().collect::<Vec<_>>(),
        Purpose::Alignment,
        2,
    )
    .expect("features");
    for (k, ((x, y), o)) in f.iter().zip(&g).zip(&own).enumerate() {
        let (n, d) = (x.grid, x.dim);
        let mirror = |i: usize| (i / n) * n + (n - 1 - i % n);
        let scale = x.desc.iter().map(|v| v.abs()).fold(0.0f32, f32::max);
        let (mut worst, mut own_gap) = (0.0f32, 0.0f32);
        for i in 0..n * n {
            for c in 0..d {
                worst = worst.max((x.desc[i * d + c] - y.desc[mirror(i) * d + c]).abs());
                own_gap = own_gap.max((o.desc[i * d + c] - x.desc[i * d + c]).abs());
            }
        }
        eprintln!("view {k}: mirrored difference {worst:.2e}, own against averaged {own_gap:.2e}, scale {scale:.2}");
        assert!(
            worst <= 1e-3 * scale,
            "view {k}: {worst} against scale {scale}"
        );
        assert!(
            own_gap >= 0.05 * scale,
            "view {k}: the average is the view's own"
        );
        let (sx, sy) = (
            x.saliency.as_ref().expect("saliency"),
            y.saliency.as_ref().expect("saliency"),
        );
        for i in 0..n * n {
            assert!(
                (sx[i] - sy[mirror(i)]).abs() <= 1e-3,
                "view {k}: saliency at {i}"
            );
        }
    }
    // And the heading they decide: spot turned by 97° is turned back (the shift search alone).
    let s = MatchSettings {
        refine_degrees: vec![],
        align_mirror: true,
        ..settings()
    };
    let (copy, _) = shuffled(&spot, 5);
    let al = align(&mut vit, &spot, &rotated(&copy, -97.0), &s).expect("align");
    assert_eq!(al.shift, 3, "scores {:?}", al.scores);
}

#[test]
fn alignment_recovers_every_heading() {
    let mut vit = vit();
    let spot = load_mesh(&repo_root().join("examples/spot.obj"))
        .expect("spot")
        .0;
    check_alignment(&mut vit, &spot, "spot");
    if let Some(sh) = shared() {
        let human = load_mesh(&sh.join("data/FAUST_5k/shapes/tr_reg_000.off"))
            .expect("faust")
            .0;
        check_alignment(&mut vit, &human, "tr_reg_000");
    }
}

/// The median error (×100/√area(B)) of sampled self-matches of `a` onto `b`, a copy of `a` with its
/// vertices permuted by `perm`: the identity through the permutation is the truth (exact
/// geodesics on B).
fn median_self_error(
    a: &Mesh,
    b: &Mesh,
    perm: &[u32],
    matches: &[semmap::matching::Correspondence],
) -> f64 {
    let g = semmap::geodesic::SteinerGeodesics::new(b, 2).expect("geodesics");
    let scale = 100.0 / b.area().sqrt();
    let mut err: Vec<f64> = matches
        .iter()
        .step_by((matches.len() / 150).max(1))
        .map(|m| {
            let fa = a.faces[m.a.face as usize];
            // The image of A's point on B: the same barycentrics in the permuted face.
            let truth = SurfacePoint::Vertex(perm[fa[m.a.nearest_corner()] as usize]);
            let q = m.b.surface_point();
            scale * g.distance_to(&truth, &[q]).expect("distance")[0]
        })
        .collect();
    err.sort_by(f64::total_cmp);
    let median = err[err.len() / 2];
    eprintln!(
        "self-match median error {median:.2} (×100/√area) over {} sampled matches",
        err.len()
    );
    median
}

#[test]
fn a_second_model_matches_while_the_first_orients() {
    // The int8 copy scripts/setup.sh makes, for the matching views only (`--match-model`).
    let p = default_model_path().expect("default model");
    let q = semmap::pair::int8_copy_path(&p);
    let spec = ModelSpec::for_model(&q, None).expect("int8 spec");
    let mut int8 = Vit::load(&q, spec, 0).expect("load the int8 ViT");
    let mut fp32 = vit();
    let spot = load_mesh(&repo_root().join("examples/spot.obj"))
        .expect("spot")
        .0;
    let (copy, perm) = shuffled(&spot, 11);
    let b = rotated(&copy, 90.0);
    let s = settings();
    let run = |vit: &mut Vit, second: Option<&mut Vit>| {
        semmap::matching::fuzzy_matches_shared(
            vit,
            second,
            &spot,
            &b,
            &s,
            &upright(),
            None,
            |_, _, _| {},
        )
        .expect("matches")
    };
    let plain = run(&mut fp32, None);
    let mixed = run(&mut fp32, Some(&mut int8));
    let alone = run(&mut int8, None);
    // The orientation is the first model's, score for score.
    let scores = |m: &semmap::matching::MatchSet| m.alignment.as_ref().map(|a| a.scores.clone());
    assert_eq!(scores(&mixed), scores(&plain));
    assert_eq!(mixed.alignment.as_ref().map(|a| a.shift), Some(9));
    // The matches are the second model's: those of the int8 model alone (same heading, B turned
    // back the same way), not the first's (self-matches pair the same patches with either model,
    // at the descriptors' own similarities).
    let ends = |m: &semmap::matching::MatchSet| {
        m.matches
            .iter()
            .map(|c| (c.a.face, c.b.face, c.similarity.to_bits()))
            .collect::<Vec<_>>()
    };
    let turns = |m: &semmap::matching::MatchSet| {
        m.orientation.as_ref().map(|o| (o.rotation_a, o.rotation_b))
    };
    assert_eq!(turns(&mixed), turns(&plain));
    if turns(&alone) == turns(&plain) {
        assert_eq!(ends(&mixed), ends(&alone));
    }
    assert_ne!(ends(&mixed), ends(&plain));
    // And as good as the first's.
    let (em, ep) = (
        median_self_error(&spot, &b, &perm, &mixed.matches),
        median_self_error(&spot, &b, &perm, &plain.matches),
    );
    assert!(em < 5.0 && em < 1.5 * ep, "median {em} against {ep}");
}

/// `turn_b` turns B beyond the heading the alignment finds (the heading used is the one found plus
/// the turn, B's rotation with it), and beyond B as given where the alignment is skipped: spot's
/// matches onto a copy of itself turned half a turn land where they should with the turn only.
#[test]
fn turn_b_turns_b_beyond_the_heading_found() {
    let mut vit = vit();
    let spot = load_mesh(&repo_root().join("examples/spot.obj"))
        .expect("spot")
        .0;
    let (copy, perm) = shuffled(&spot, 13);
    let s = MatchSettings {
        refine_degrees: vec![],
        ..settings()
    };
    let b = rotated(&copy, 90.0);
    let plain = semmap::orient::orient(&mut vit, &spot, &b, &s, &upright()).expect("orient");
    let turned_s = MatchSettings {
        turn_b: 180.0,
        ..s.clone()
    };
    let turned =
        semmap::orient::orient(&mut vit, &spot, &b, &turned_s, &upright()).expect("orient");
    assert_eq!(plain.alignment.shift, 9);
    assert_eq!(turned.alignment.scores, plain.alignment.scores);
    assert!(
        (turned.alignment.degrees - (plain.alignment.degrees + 180.0).rem_euclid(360.0)).abs()
            < 1e-3,
        "{} against {}",
        turned.alignment.degrees,
        plain.alignment.degrees
    );
    let want = semmap_render::matmul(&rot_y(180.0), &plain.rotation_b);
    for i in 0..3 {
        for j in 0..3 {
            assert!((turned.rotation_b[i][j] - want[i][j]).abs() < 1e-5);
        }
    }
    // No alignment: B is taken as given, then turned.
    let half = rotated(&copy, 180.0);
    let skip = MatchSettings {
        skip_alignment: true,
        ..s
    };
    let matched = |vit: &mut Vit, s: &MatchSettings| {
        let set = fuzzy_matches(vit, &spot, &half, s, &upright(), |_, _, _| {}).expect("matches");
        median_self_error(&spot, &half, &perm, &set.matches)
    };
    let as_given = matched(&mut vit, &skip);
    let back = matched(
        &mut vit,
        &MatchSettings {
            turn_b: 180.0,
            ..skip
        },
    );
    eprintln!(
        "half-turned spot, no alignment: median {as_given:.2} as given, {back:.2} turned back"
    );
    assert!(
        back < 5.0 && as_given > 3.0 * back,
        "{as_given} as given, {back} turned back"
    );
}

#[test]
fn self_matches_land_near_the_truth() {
    let mut vit = vit();
    let spot = load_mesh(&repo_root().join("examples/spot.obj"))
        .expect("spot")
        .0;
    let (copy, perm) = shuffled(&spot, 11);
    let b = rotated(&copy, 90.0);
    let set =
        fuzzy_matches(&mut vit, &spot, &b, &settings(), &upright(), |_, _, _| {}).expect("matches");
    // B = R_y(90°)·A, so B is turned back by 270° (shift 9 of 12).
    assert_eq!(
        set.alignment.as_ref().map(|a| a.shift),
        Some(9),
        "{:?}",
        set.alignment
    );
    assert!(set.matches.len() > 300, "{} matches", set.matches.len());
    let median = median_self_error(&spot, &b, &perm, &set.matches);
    assert!(median < 5.0, "median {median}");
    // Right self-matches are consistent with one orientation-preserving map, and confident.
    let c = semmap::orient::consistency(&spot, &b, &set.matches);
    let conf = semmap::pair::report::confidence(&c);
    eprintln!("self-matches: {c:?}, confidence {conf:.2}");
    assert!(conf > 0.9 && c.handedness > 0.3, "{c:?} confidence {conf}");
    // The same matches with B's ends dealt out at random (matches at chance) are not.
    let mut dealt = set.matches.clone();
    let mut s = 7u64;
    for i in (1..dealt.len()).rev() {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let j = (s >> 33) as usize % (i + 1);
        let (bi, bj) = (dealt[i].b, dealt[j].b);
        dealt[i].b = bj;
        dealt[j].b = bi;
    }
    let cd = semmap::orient::consistency(&spot, &b, &dealt);
    let conf_d = semmap::pair::report::confidence(&cd);
    assert!(conf_d < 0.1, "{cd:?} confidence {conf_d}");
    // Onto B's mirror image (x negated: the same faces, now inward, which the measure turns
    // outward by the enclosed volume), the map reverses orientation.
    let mut mirror = b.clone();
    for v in &mut mirror.vertices {
        v[0] = -v[0];
    }
    let cm = semmap::orient::consistency(&spot, &mirror, &set.matches);
    assert!(cm.handedness < -0.3 && cm.global_handedness < 0.0, "{cm:?}");
    // The match file round-trips.
    let dir = tempfile::tempdir().expect("tmp");
    let p = dir.path().join("m.bin");
    save_matches(&p, &set.matches).expect("save");
    assert_eq!(load_matches(&p).expect("load"), set.matches);
    std::fs::write(&p, b"SEMMAPM1\x05\0\0\0\0\0\0\0").expect("write");
    assert!(load_matches(&p)
        .expect_err("truncated")
        .to_string()
        .contains("truncated"));
}

#[test]
fn upright_animals_get_a_sensible_front() {
    let Some(sh) = shared() else { return };
    let ds = semmap::bench::Dataset::open(&sh.join("data/SMAL_r")).expect("SMAL_r");
    let mut vit = vit();
    let up = UpAxis::NegY.rotation();
    for (na, nb) in [
        ("MaleLion800", "hippo_alpha"),
        ("hippo_alpha", "MaleLion800"),
        ("cow2", "450-122410176-lions-natural-habitat"),
    ] {
        let load = |n: &str| {
            let mut m = load_mesh(&ds.shape(n)).expect("shape").0;
            semmap::rotate_mesh(&mut m, &up);
            m.normalize_unit_box();
            m
        };
        let (a, b) = (load(na), load(nb));
        let ga = semmap::eval::load_vts(&ds.corres(na), a.vertices.len()).expect("vts");
        let gb = semmap::eval::load_vts(&ds.corres(nb), b.vertices.len()).expect("vts");
        let gt = semmap::bench::gt_heading(&a, &b, &ga, &gb);
        let al = align(&mut vit, &a, &b, &settings()).expect("align");
        let err = semmap::bench::angle_diff(al.degrees as f64, gt);
        eprintln!(
            "{na} → {nb}: GT {gt:.0}°, found {}° (error {err:.0}°)",
            al.degrees
        );
        assert!(
            err <= 30.0,
            "{na} → {nb}: GT {gt:.0}°, found {}°",
            al.degrees
        );
    }
}

/// Axis-aligned rotations of B (an up axis, then quarter turns about it), each with a 7°
/// heading offset, on shuffled copies: the search recovers B's rotation against A (upright, fixed),
/// with the default's preference for B's up equal to A's.
/// On spot every up axis with two headings half a turn apart (12 rotations; each quarter turn of the
/// heading three times); on a FAUST human one rotation per up axis (the suite's time: all 24 on spot
/// took 7 of the suite's minutes).
/// Judged by the mean distance between corresponding vertices after the found rotation (unit box):
/// a wrong up axis or a heading off by ≥ 30° moves them by ≥ 0.2; the true rotation leaves ~0.04.
#[test]
fn orientation_search_recovers_every_up_axis_and_heading() {
    use semmap::orient::{orient, UpChoice};
    let mut vit = vit();
    let s = MatchSettings {
        refine_degrees: vec![],
        ..settings()
    };
    let mut shapes = vec![(
        "spot",
        load_mesh(&repo_root().join("examples/spot.obj"))
            .expect("spot")
            .0,
        2,
    )];
    if let Some(sh) = shared() {
        shapes.push((
            "tr_reg_000",
            load_mesh(&sh.join("data/FAUST_5k/shapes/tr_reg_000.off"))
                .expect("FAUST")
                .0,
            1,
        ));
    }
    // As the default has it (shapes taken to share an up axis: B's equal to A's preferred unless
    // another scores 25 % more), so the preference is checked never to hide a B turned otherwise.
    let up = UpChoice {
        a: Some(Up::Axis(UpAxis::PosY)),
        b: None,
        pooled: true,
        weak: None,
        search_weak_b: false,
    };
    for (name, a, turns) in &shapes {
        let mut a = a.clone();
        a.normalize_unit_box();
        let mut wrong = Vec::new();
        for (k, axis) in UpAxis::ALL.iter().enumerate() {
            for quarter in (0..4).filter(|q| *q == k % 4 || (*turns == 2 && *q == (k + 2) % 4)) {
                let deg = 90.0 * quarter as f32 + 7.0;
                let tip = semmap_render::transpose(&axis.rotation());
                let mut b = rotated(&a, deg);
                semmap::rotate_mesh(&mut b, &tip);
                let (b, perm) = shuffled(&b, (k * 4 + quarter) as u64);
                let o = orient(&mut vit, &a, &b, &s, &up).expect("orient");
                let mean = a
                    .vertices
                    .iter()
                    .enumerate()
                    .map(|(i, p)| {
                        let q = b.vertices[perm[i] as usize].map(|x| x as f32);
                        let r = semmap_render::apply(&o.rotation_b, q);
                        ((0..3).map(|c| (p[c] as f32 - r[c]).powi(2)).sum::<f32>()).sqrt()
                    })
                    .sum::<f32>()
                    / a.vertices.len() as f32;
                eprintln!(
                    "{name} {axis} {deg}°: found {} {}° (mean distance {mean:.3}, margin {:.3})",
                    o.up_b, o.alignment.degrees, o.relative_margin
                );
                if mean > 0.12 {
                    wrong.push(format!(
                        "{axis} {deg}°: found {} {}° ({mean:.3})",
                        o.up_b, o.alignment.degrees
                    ));
                }
            }
        }
        assert!(wrong.is_empty(), "{name}: {wrong:?}");
    }
}
