//! The model spec path: the default DinoV2 spec, a spec on another output of the same backbone, a
//! second (toy) ViT with another patch size, and models that do not fit, each with its message.

use std::path::PathBuf;

use semmap_onnx::{default_model_path, ModelSpec, Purpose, Vit};

fn test_model(name: &str) -> PathBuf {
    let dir = default_model_path()
        .expect("default model")
        .parent()
        .expect("dir")
        .join("test");
    dir.join(name)
}

fn image(size: usize) -> Vec<u8> {
    (0..size * size * 3)
        .map(|i| ((i * 7919) % 251) as u8)
        .collect()
}

fn load_err(path: &std::path::Path, spec: ModelSpec) -> String {
    Vit::load(path, spec, 1)
        .err()
        .expect("should be rejected")
        .to_string()
}

#[test]
fn default_spec_fits_the_default_model() {
    let path = default_model_path().expect("default model");
    let spec = ModelSpec::for_model(&path, None).expect("built-in spec");
    assert_eq!(spec, ModelSpec::dinov2_default());
    let mut vit = Vit::load(&path, spec, 0).expect("load");
    let img = image(224);
    let f = vit
        .extract(&[&img, &img], 224, Purpose::Matching)
        .expect("extract");
    assert_eq!(f.len(), 2);
    assert_eq!((f[0].grid, f[0].dim, f[0].desc.len()), (16, 384, 256 * 384));
    let s = f[0].saliency.as_ref().expect("saliency");
    assert!(s.iter().all(|v| (0.0..=1.0).contains(v)) && s.contains(&1.0));
    assert_eq!(f[0], f[1], "same image, same features");
    assert!(vit
        .check_size(230)
        .expect_err("not a multiple")
        .to_string()
        .contains("multiple of the patch size 14"));
}

#[test]
fn spec_on_the_tokens_output_of_the_same_backbone() {
    let path = default_model_path().expect("default model");
    let spec = ModelSpec {
        matching_output: "tokens".into(),
        attention_output: None,
        ..ModelSpec::dinov2_default()
    };
    let mut vit = Vit::load(&path, spec, 0).expect("load");
    let f = vit
        .extract(&[&image(224)], 224, Purpose::Matching)
        .expect("extract");
    assert_eq!((f[0].grid, f[0].dim), (16, 384));
    assert!(f[0].saliency.is_none());
    // Different from the layer-9 keys.
    let mut keys = Vit::load(&path, ModelSpec::dinov2_default(), 0).expect("load");
    let k = keys
        .extract(&[&image(224)], 224, Purpose::Matching)
        .expect("extract");
    assert_ne!(f[0].desc, k[0].desc);
}

#[test]
fn a_second_model_with_its_own_spec_file() {
    let path = test_model("patch16.onnx");
    let spec = ModelSpec {
        patch_size: 16,
        prefix_tokens: 0,
        attention_output: None,
        saliency_heads: vec![],
        ..ModelSpec::dinov2_default()
    };
    // The spec as a JSON file beside a copy of the model is picked up by `for_model`.
    let dir = tempfile::tempdir().expect("tmp");
    let model = dir.path().join("toy.onnx");
    std::fs::copy(&path, &model).expect("copy");
    std::fs::write(
        dir.path().join("toy.json"),
        serde_json::to_string(&spec).expect("json"),
    )
    .expect("write");
    let loaded = ModelSpec::for_model(&model, None).expect("spec beside the model");
    assert_eq!(loaded, spec);
    let mut vit = Vit::load(&model, loaded, 1).expect("load");
    let f = vit
        .extract(&[&image(320)], 320, Purpose::Alignment)
        .expect("extract");
    assert_eq!((f[0].grid, f[0].dim), (20, 8));
    // Without a spec the model is refused with a clear message.
    std::fs::remove_file(dir.path().join("toy.json")).expect("rm");
    let e = ModelSpec::for_model(&model, None)
        .expect_err("no spec")
        .to_string();
    assert!(e.contains("no model spec") && e.contains("toy.onnx"), "{e}");
}

#[test]
fn models_that_do_not_fit_are_rejected_before_any_work() {
    let spec = ModelSpec {
        attention_output: None,
        saliency_heads: vec![],
        ..ModelSpec::dinov2_default()
    };
    // Patch grid: a 16-pixel-patch model described as 14.
    let e = load_err(
        &test_model("patch16.onnx"),
        ModelSpec {
            prefix_tokens: 0,
            ..spec.clone()
        },
    );
    assert!(
        e.contains("patch16.onnx") && e.contains("probe run") && e.contains("patches"),
        "{e}"
    );
    let e = load_err(&test_model("rank2.onnx"), spec.clone());
    assert!(e.contains("rank 2") && e.contains("expected 3"), "{e}");
    let e = load_err(&test_model("int_output.onnx"), spec.clone());
    assert!(e.contains("not float32"), "{e}");
    // A model whose descriptors are NaN: the probe run says so.
    let e = load_err(
        &test_model("nan_output.onnx"),
        ModelSpec {
            patch_size: 16,
            prefix_tokens: 0,
            ..spec.clone()
        },
    );
    assert!(
        e.contains("nan_output.onnx") && e.contains("probe run") && e.contains("NaN"),
        "{e}"
    );
    // Values no graph is needed to refuse, refused before the model is loaded: a probe image of
    // 2^40 pixels a side, a zero std.
    for (bad, what) in [
        (
            ModelSpec {
                fixed_size: Some(1 << 40),
                ..spec.clone()
            },
            "fixed_size",
        ),
        (
            ModelSpec {
                std: [0.2, 0.0, 0.2],
                ..spec.clone()
            },
            "std",
        ),
    ] {
        let e = load_err(&test_model("patch16.onnx"), bad);
        assert!(e.contains("patch16.onnx") && e.contains(what), "{e}");
    }
    let e = load_err(
        &default_model_path().expect("m"),
        ModelSpec {
            matching_output: "keys7".into(),
            ..spec.clone()
        },
    );
    assert!(
        e.contains("no output named 'keys7'") && e.contains("keys9"),
        "{e}"
    );
    let e = load_err(
        &default_model_path().expect("m"),
        ModelSpec {
            input: "pixels".into(),
            ..spec.clone()
        },
    );
    assert!(e.contains("no input named 'pixels'"), "{e}");
    let e = load_err(
        &default_model_path().expect("m"),
        ModelSpec {
            layout: "NHWC".into(),
            ..spec
        },
    );
    assert!(e.contains("NHWC"), "{e}");
    let bad = tempfile::NamedTempFile::new().expect("tmp");
    std::fs::write(bad.path(), "{\"input\": 3}").expect("write");
    let e = ModelSpec::load(bad.path())
        .expect_err("bad json")
        .to_string();
    assert!(e.contains("model spec"), "{e}");
}
