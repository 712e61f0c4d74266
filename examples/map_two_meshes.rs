//! Map two meshes through the library API, as `semmap A B` does, in a few dozen lines.
//!
//!     cargo run --release --example map_two_meshes -- A B OUT [--quick]
//!
//! `--quick` uses a small view set and a short schedule (a minute on a laptop: what CI runs on
//! spot). Writes OUT/a_to_b.txt, OUT/b_to_a.txt, OUT/report.json and the pictures, then evaluates
//! the saved map at the centroid of A's first face.

use std::path::PathBuf;

use semmap::cache::StageCache;
use semmap::pair::{self, Event, PairInputs, PairSettings};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let quick = args.iter().any(|a| a == "--quick");
    let files: Vec<&String> = args.iter().filter(|a| !a.starts_with("--")).collect();
    let [a, b, out] = files[..] else {
        return Err("usage: map_two_meshes A B OUT [--quick]".into());
    };
    let inputs = PairInputs::new(a, b);
    // The defaults of `semmap A B` for these two files (the orientation policy follows their formats).
    let mut settings = PairSettings::for_files(&inputs.a, &inputs.b);
    if quick {
        settings.matching.views = (4, 2);
        settings.distil.iterations = 300;
        if let Some(r) = settings.refine.as_mut() {
            r.k_end = 40;
            r.distil.iterations = 100;
        }
    }
    let out = PathBuf::from(out);
    let cache = StageCache::new(&out, true);
    // The pipeline reports stages and messages; a caller may also stay silent (`&mut |_| {}`).
    let mut on_event = |e: Event| match e {
        Event::Start { stage, steps } => eprintln!("{stage:?}: {steps} steps"),
        Event::Message { text, .. } => eprintln!("{text}"),
        _ => {}
    };
    let mut map = pair::run(&inputs, &settings, &cache, &mut on_event)?;
    map.write(&out)?;
    let m = &map.report.metrics;
    println!(
        "{} fuzzy matches, cones A {:?} / B {:?}; Inv {:.2}%, Bij {:.4}; wrote {}",
        map.report.fuzzy_matches,
        map.cones.a.as_array(),
        map.cones.b.as_array(),
        m.inv_percent,
        m.bij,
        out.display()
    );
    // The saved map, loaded back, at a point that is no vertex.
    let saved = pair::SavedMap::load(&out)?;
    let centre = semmap::metrics::FacePoint {
        face: 0,
        bary: [1.0 / 3.0; 3],
    };
    let image = saved.apply(&[centre])?[0];
    println!(
        "the centroid of A's face 0 maps to B's face {} at {:?}",
        image.face, image.bary
    );
    Ok(())
}
