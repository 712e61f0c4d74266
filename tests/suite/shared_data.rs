//! `semmap check` on the shared benchmark data agrees with the data's own README tables.

use semmap::mesh::{load_mesh, validate};
use semmap_tests::{benchmark_shapes, shared};

/// The single-mesh table of ../shared/data/meshes/README.md:
/// | shape | V | F | E | boundary edges | non-manifold edges | components | Euler chi | genus | ok | notes |
#[test]
fn single_meshes_match_the_readme_table() {
    let Some(root) = shared() else { return };
    let dir = root.join("data/meshes");
    let readme = std::fs::read_to_string(dir.join("README.md")).expect("README");
    let mut checked = 0;
    for line in readme
        .lines()
        .filter(|l| l.starts_with("| ") && l.contains(".obj |"))
    {
        let c: Vec<&str> = line.split('|').map(str::trim).collect();
        let name = c[1];
        let num = |i: usize| {
            c[i].parse::<i64>()
                .unwrap_or_else(|_| panic!("{name}: column {i} = {}", c[i]))
        };
        let (m, _) = load_mesh(&dir.join(name)).unwrap_or_else(|e| panic!("{e}"));
        let r = validate(&m);
        assert_eq!(r.vertices as i64, num(2), "{name} V");
        assert_eq!(r.faces as i64, num(3), "{name} F");
        assert_eq!(r.edges as i64, num(4), "{name} E");
        assert_eq!(r.boundary_edges as i64, num(5), "{name} boundary edges");
        assert_eq!(
            r.non_manifold_edges as i64,
            num(6),
            "{name} non-manifold edges"
        );
        assert_eq!(r.components as i64, num(7), "{name} components");
        assert_eq!(r.euler_characteristic, num(8), "{name} Euler");
        let suitable = c[10] == "yes";
        assert_eq!(r.is_genus0_surface(), suitable, "{name}: suitability");
        match c[9] {
            "-" => assert!(
                r.genus.is_none() || r.boundary_edges > 0,
                "{name}: genus {:?}",
                r.genus
            ),
            // cow: odd χ on an edge-manifold closed mesh — a pinched vertex, which we report as such.
            "0.5" => assert!(r.genus.is_none() && r.non_manifold_vertices > 0, "{name}"),
            g => assert_eq!(
                r.genus,
                Some(g.parse::<i64>().expect("genus")),
                "{name} genus"
            ),
        }
        if line.contains("unreferenced vertices") {
            assert!(r.unreferenced_vertices > 0, "{name}");
        }
        checked += 1;
    }
    assert_eq!(checked, 16, "rows read from the table");
}

#[test]
fn every_benchmark_shape_is_a_closed_genus0_surface() {
    let Some(root) = shared() else { return };
    let mut n = 0;
    for p in benchmark_shapes(&root) {
        let (m, _) = load_mesh(&p).unwrap_or_else(|e| panic!("{e}"));
        let r = validate(&m);
        r.require_genus0(&p).unwrap_or_else(|e| panic!("{e}"));
        n += 1;
    }
    assert_eq!(n, 20 + 25 + 24);
}
