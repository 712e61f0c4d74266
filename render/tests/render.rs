//! Renderer checks against analytic shapes, and Embree vs obvhs.

use semmap_render::*;

/// UV sphere of radius `r` (fine enough that it is within 0.1% of the true sphere).
fn uv_sphere(r: f32, n_lat: u32, n_lon: u32) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
    let mut v = vec![[0.0, r, 0.0]];
    for i in 1..n_lat {
        let t = std::f32::consts::PI * i as f32 / n_lat as f32;
        for j in 0..n_lon {
            let p = std::f32::consts::TAU * j as f32 / n_lon as f32;
            v.push([r * t.sin() * p.cos(), r * t.cos(), r * t.sin() * p.sin()]);
        }
    }
    v.push([0.0, -r, 0.0]);
    let ring = |i: u32, j: u32| 1 + (i - 1) * n_lon + (j % n_lon);
    let south = v.len() as u32 - 1;
    let mut f = Vec::new();
    for j in 0..n_lon {
        f.push([0, ring(1, j + 1), ring(1, j)]);
        f.push([south, ring(n_lat - 1, j), ring(n_lat - 1, j + 1)]);
    }
    for i in 1..n_lat - 1 {
        for j in 0..n_lon {
            f.push([ring(i, j), ring(i, j + 1), ring(i + 1, j)]);
            f.push([ring(i + 1, j), ring(i, j + 1), ring(i + 1, j + 1)]);
        }
    }
    (v, f)
}

fn cuboid(s: [f32; 3]) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
    let v = (0..8)
        .map(|i| [0, 1, 2].map(|k| if i & (1 << k) == 0 { -s[k] } else { s[k] }))
        .collect();
    let f = vec![
        [0, 2, 1],
        [1, 2, 3],
        [4, 5, 6],
        [5, 7, 6],
        [0, 1, 4],
        [1, 5, 4],
        [2, 6, 3],
        [3, 6, 7],
        [0, 4, 2],
        [2, 4, 6],
        [1, 3, 5],
        [3, 7, 5],
    ];
    (v, f)
}

fn settings(size: u32) -> RenderSettings {
    RenderSettings {
        size,
        fov: Fov::Degrees(4.5),
        spp: 1,
        ..Default::default()
    }
}

fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[test]
fn sphere_silhouette_depth_and_normals_are_analytic() {
    let r = 0.5;
    let (v, f) = uv_sphere(r, 96, 192);
    let ren = Renderer::new(&v, &f, settings(128)).expect("renderer");
    let g = ren.gbuffer(&View::from_angles(30.0, 20.0));
    let cam = ren.camera();
    let (mut inside, mut checked) = (0, 0);
    for y in 0..128u32 {
        for x in 0..128u32 {
            let d = ren.ray_dir(x as f32 + 0.5, y as f32 + 0.5);
            // Ray–sphere: |cam + t d|² = r².
            let b = dot(cam, d);
            let c = dot(cam, cam) - r * r;
            let disc = b * b - c;
            let i = (y * 128 + x) as usize;
            let miss_dist = (dot(cam, cam) - b * b).sqrt(); // distance of the ray from the centre
            if miss_dist < r * 0.995 {
                let t = -b - disc.sqrt();
                assert_ne!(g.face[i], NO_FACE, "pixel ({x},{y}) should hit");
                assert!((g.depth[i] - t).abs() < 2e-3, "depth {} vs {t}", g.depth[i]);
                let p = [0, 1, 2].map(|k| cam[k] + t * d[k]);
                let n = p.map(|c| c / r);
                assert!(dot(n, g.normal[i]) > 0.995, "normal at ({x},{y})");
                inside += 1;
            } else if miss_dist > r * 1.001 {
                assert_eq!(g.face[i], NO_FACE, "pixel ({x},{y}) should miss");
            }
            checked += 1;
        }
    }
    assert!(inside > 128 * 128 / 3, "{inside} of {checked}");
}

#[test]
fn box_front_face_is_flat_at_the_right_depth() {
    let s = [0.3, 0.2, 0.25];
    let (v, f) = cuboid(s);
    let ren = Renderer::new(&v, &f, settings(96)).expect("renderer");
    let g = ren.gbuffer(&View::from_angles(0.0, 0.0));
    let cam = ren.camera();
    let mut n_front = 0;
    for y in 0..96u32 {
        for x in 0..96u32 {
            let d = ren.ray_dir(x as f32 + 0.5, y as f32 + 0.5);
            let t = (cam[2] - s[2]) / -d[2];
            let p = [cam[0] + t * d[0], cam[1] + t * d[1]];
            let i = (y * 96 + x) as usize;
            if p[0].abs() < s[0] * 0.99 && p[1].abs() < s[1] * 0.99 {
                assert!((g.depth[i] - t).abs() < 1e-3);
                assert!(g.normal[i][2] > 0.5, "front normal {:?}", g.normal[i]);
                n_front += 1;
            } else if p[0].abs() > s[0] * 1.02 || p[1].abs() > s[1] * 1.02 {
                // Beyond the front face's outline by more than the (near-orthographic) side band.
                assert_eq!(g.face[i], NO_FACE);
            }
        }
    }
    assert!(n_front > 1000);
}

#[test]
fn lifted_points_reproject_into_their_pixel_in_every_view() {
    let (v, f) = uv_sphere(0.45, 32, 64);
    let ren = Renderer::new(
        &v,
        &f,
        RenderSettings {
            size: 64,
            spp: 1,
            ..Default::default()
        },
    )
    .expect("renderer");
    for view in matching_views(4, 3) {
        let g = ren.gbuffer(&view);
        for y in (0..64).step_by(3) {
            for x in (0..64).step_by(3) {
                let Some((face, b)) = g.lift(x, y) else {
                    continue;
                };
                let c = f[face as usize].map(|i| v[i as usize]);
                let p = [0, 1, 2].map(|k| b[0] * c[0][k] + b[1] * c[1][k] + b[2] * c[2][k]);
                let q = ren.project(apply(&view.rotation, p));
                assert!(
                    (q[0] - (x as f32 + 0.5)).abs() < 1e-2
                        && (q[1] - (y as f32 + 0.5)).abs() < 1e-2,
                    "{q:?} vs ({x},{y})"
                );
            }
        }
    }
}

#[test]
fn rotating_the_shape_equals_rotating_the_view() {
    let (v, f) = cuboid([0.3, 0.2, 0.25]);
    let view = View::from_angles(40.0, -25.0);
    let rotated: Vec<[f32; 3]> = v.iter().map(|&p| apply(&view.rotation, p)).collect();
    let st = RenderSettings {
        size: 64,
        spp: 1,
        fov: Fov::Degrees(4.0),
        ..Default::default()
    };
    let a = Renderer::new(&v, &f, st).expect("a").gbuffer(&view);
    let b = Renderer::new(&rotated, &f, st)
        .expect("b")
        .gbuffer(&View::from_angles(0.0, 0.0));
    let same = a.face.iter().zip(&b.face).filter(|(x, y)| x == y).count();
    assert!(
        same as f64 >= 0.999 * a.face.len() as f64,
        "{same} of {}",
        a.face.len()
    );
    for i in 0..a.face.len() {
        if a.face[i] != NO_FACE && a.face[i] == b.face[i] {
            assert!((0..3).all(|k| (a.bary[i][k] - b.bary[i][k]).abs() < 1e-3));
            assert!((0..3).all(|k| (a.normal[i][k] - b.normal[i][k]).abs() < 1e-3));
        }
    }
}

#[test]
fn embree_and_obvhs_agree() {
    let (v, f) = uv_sphere(0.45, 40, 80);
    let mut st = RenderSettings {
        size: 96,
        spp: 4,
        ..Default::default()
    };
    let views = alignment_views(3);
    let e = Renderer::new(&v, &f, st)
        .expect("embree")
        .render_all(&views, |_| {});
    st.backend = Backend::Obvhs;
    let o = Renderer::new(&v, &f, st)
        .expect("obvhs")
        .render_all(&views, |_| {});
    let (mut hits, mut same, mut diff, mut n) = (0usize, 0usize, 0f64, 0usize);
    for (a, b) in e.iter().zip(&o) {
        for i in 0..a.gbuffer.face.len() {
            if a.gbuffer.face[i] != NO_FACE || b.gbuffer.face[i] != NO_FACE {
                hits += 1;
                same += (a.gbuffer.face[i] == b.gbuffer.face[i]) as usize;
            }
            for c in 0..3 {
                diff += (a.rgb[i][c] as f64 - b.rgb[i][c] as f64).abs();
                n += 1;
            }
        }
    }
    assert!(same as f64 >= 0.9999 * hits as f64, "{same} of {hits}");
    assert!(
        diff / (n as f64) < 0.5,
        "mean abs difference {} of 255",
        diff / n as f64
    );
}

#[test]
fn images_are_lit_coloured_and_normalised() {
    let (v, f) = uv_sphere(0.45, 32, 64);
    let view = View::from_angles(0.0, 0.0);
    let col = Renderer::new(
        &v,
        &f,
        RenderSettings {
            size: 64,
            ..Default::default()
        },
    )
    .expect("r")
    .render(&view);
    let white = Renderer::new(
        &v,
        &f,
        RenderSettings {
            size: 64,
            lights: LightColors::White,
            ..Default::default()
        },
    )
    .expect("r")
    .render(&view);
    let max = col
        .rgb
        .iter()
        .flat_map(|c| c.iter().copied())
        .max()
        .expect("pixels");
    assert_eq!(max, 255, "normalised by the image maximum");
    for (i, (c, w)) in col.rgb.iter().zip(&white.rgb).enumerate() {
        let (x, y) = ((i % 64) as i32, (i / 64) as i32);
        let near_shape = (-1..=1).any(|dy| {
            (-1..=1).any(|dx| {
                col.gbuffer
                    .lift((x + dx).clamp(0, 63) as u32, (y + dy).clamp(0, 63) as u32)
                    .is_some()
            })
        });
        if !near_shape {
            assert_eq!(*c, [0, 0, 0], "background is black");
        }
        assert!(w[0] == w[1] && w[1] == w[2], "white lights give grey");
    }
    // Coloured lights colour the image: some pixels are clearly not grey.
    let chroma = col
        .rgb
        .iter()
        .filter(|c| c.iter().max().expect("c") - c.iter().min().expect("c") > 40)
        .count();
    assert!(chroma > 100, "{chroma} coloured pixels");
    // Shadows darken: the same scene without shadow rays is never darker.
    let ns = Renderer::new(
        &v,
        &f,
        RenderSettings {
            size: 64,
            shadows: false,
            ..Default::default()
        },
    )
    .expect("r")
    .render(&view);
    let (s1, s2): (u64, u64) = (
        col.rgb
            .iter()
            .map(|c| c.iter().map(|&x| x as u64).sum::<u64>())
            .sum(),
        ns.rgb
            .iter()
            .map(|c| c.iter().map(|&x| x as u64).sum::<u64>())
            .sum(),
    );
    assert!(s1 < s2, "shadows {s1} vs none {s2}");
}

#[test]
fn view_sets_have_the_reference_sizes_and_angles() {
    let a = alignment_views(12);
    assert_eq!(a.len(), 12);
    assert!((a[1].phi - 30.0).abs() < 1e-6);
    let m = matching_views(20, 10);
    assert_eq!(m.len(), 200);
    assert!((m[0].theta + 90.0).abs() < 1e-6 && (m[9].theta - 72.0).abs() < 1e-4);
}

#[test]
fn bad_settings_are_rejected() {
    let (v, f) = cuboid([0.3, 0.2, 0.25]);
    assert!(Renderer::new(
        &v,
        &f,
        RenderSettings {
            size: 0,
            ..Default::default()
        }
    )
    .is_err());
    let e = Renderer::new(
        &v,
        &f,
        RenderSettings {
            fov: Fov::Degrees(190.0),
            ..Default::default()
        },
    )
    .err();
    assert!(e.expect("error").to_string().contains("190"));
    let e = Renderer::new(
        &v,
        &f,
        RenderSettings {
            distance: 0.1,
            ..Default::default()
        },
    )
    .err();
    assert!(e.expect("error").to_string().contains("reaches the camera"));
}
