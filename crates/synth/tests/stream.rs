//! The streaming API yields what the CLI writes, deterministically.

use bodyshape_synth::render::Layer;
use bodyshape_synth::sample::{SamplerConfig, stream};
use rayon::prelude::*;

#[test]
fn stream_is_deterministic_and_renders_every_view() {
    let body = bodyshape_body::BodyModel::load(&bodyshape_body::source_tree_model_path()).expect("body");
    let scape_path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/scape.bsm.gz");
    let model = bodyshape_scape::ScapeModel::load(&scape_path, body).expect("scape");
    let config = SamplerConfig::default();
    let layers = [Layer::Mask, Layer::Edges];
    let a: Vec<_> = stream(&model, &config, 9, 0..3, &layers).collect();
    let b: Vec<_> = stream(&model, &config, 9, 0..3, &layers).collect();
    assert_eq!(a.len(), 3);
    for ((pa, ia), (pb, ib)) in a.iter().zip(&b) {
        assert_eq!(pa.index, pb.index);
        assert_eq!(pa.beta, pb.beta);
        assert_eq!(ia.len(), 2);
        for ((na, xa), (nb, xb)) in ia.iter().zip(ib) {
            assert_eq!(na, nb);
            assert_eq!(xa.mask, xb.mask);
            assert!(xa.mask.iter().filter(|&&m| m > 0).count() > 10_000, "{na}: body too small");
            let edges = xa.edges.as_ref().expect("edges");
            // Edges lie on the body.
            assert!(edges.iter().zip(&xa.mask).all(|(&e, &m)| e == 0 || m > 0));
        }
    }
    // Other seeds give other bodies.
    let c: Vec<_> = stream(&model, &config, 10, 0..1, &layers).collect();
    assert_ne!(c[0].0.beta, a[0].0.beta);
}
