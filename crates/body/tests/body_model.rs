//! The imported MakeHuman body: closed template, phenotype behaviour, model file.

use bodyshape_body::{BodyModel, Phenotype, Pose, Skinning};
use bodyshape_geometry::topology::check_closed;
use bodyshape_measure::DEFAULT_DENSITY_KG_PER_L;
use bodyshape_measure::measurements::measure_any;

#[test]
fn template_is_watertight_and_outward() {
    let m = bodyshape_testkit::model();
    check_closed(&m.template).expect("every edge shared by exactly two oppositely oriented triangles");
    assert!(bodyshape_geometry::mesh::signed_volume(&m.template) > 0.02);
    assert_eq!(m.skeleton.len(), 19);
    // Every joint lies inside the body's bounding box.
    let (lo, hi) = m.template.bounds();
    for j in m.joints(&m.template.vertices_f64()) {
        assert!((0..3).all(|k| j[k] > lo[k] && j[k] < hi[k]), "joint {j:?} outside the body");
    }
}

fn body_height_and_mass(model: &BodyModel, p: &Phenotype) -> (f64, f64) {
    let b = model.body(p, &Pose::rest(model.skeleton.len()), Skinning::Dqs);
    let m = measure_any(&b.mesh, DEFAULT_DENSITY_KG_PER_L).expect("closed body");
    (m.height_m, m.mass_kg)
}

#[test]
fn height_increases_monotonically_with_the_height_parameter() {
    let model = bodyshape_testkit::model();
    for gender in [0.0, 0.5, 1.0] {
        let mut last = 0.0;
        let mut last_skeleton = 0.0;
        for k in 0..=10 {
            let p = Phenotype { gender, height: k as f64 / 10.0, ..Default::default() };
            let (h, _) = body_height_and_mass(model, &p);
            assert!(h > last, "gender {gender}, height {}: {h} m after {last} m", p.height);
            last = h;
            // The skeleton follows: head joint above ankle joint grows too.
            let rest = model.rest_vertices(&p);
            let j = model.joints(&rest);
            let span =
                j[model.skeleton.index("head").expect("head")].y - j[model.skeleton.index("ankle_l").expect("ankle")].y;
            assert!(span > last_skeleton);
            last_skeleton = span;
        }
    }
}

/// One-at-a-time sweeps of every knob across its adult range (`ADULT_RANGES`), the
/// others at their defaults, for female, androgynous and male bodies at 25, 50 and 73 years.
#[test]
fn adult_phenotype_sweep_has_plausible_heights_and_masses() {
    use bodyshape_body::phenotype::ADULT_RANGES;
    let model = bodyshape_testkit::model();
    let (mut hmin, mut hmax, mut mmin, mut mmax) = (f64::MAX, 0.0f64, f64::MAX, 0.0f64);
    let mut count = 0;
    for gender in [0.0, 0.5, 1.0] {
        for age in [0.5, 0.6923, 0.875] {
            for (name, lo, hi) in ADULT_RANGES {
                for k in 0..=4 {
                    let mut p = Phenotype { gender, age, ..Default::default() };
                    p.set(name, lo + (hi - lo) * k as f64 / 4.0).expect("in range");
                    let (h, m) = body_height_and_mass(model, &p);
                    hmin = hmin.min(h);
                    hmax = hmax.max(h);
                    mmin = mmin.min(m);
                    mmax = mmax.max(m);
                    count += 1;
                }
            }
        }
    }
    eprintln!("adult sweep of {count} bodies: height {hmin:.3}–{hmax:.3} m, mass {mmin:.1}–{mmax:.1} kg");
    assert!(hmin >= 1.45 && hmax <= 2.05, "heights {hmin}–{hmax} m");
    assert!(mmin >= 40.0 && mmax <= 160.0, "masses {mmin}–{mmax} kg");
}

#[test]
fn model_file_round_trips_and_rejects_damage() {
    let model = bodyshape_testkit::model();
    let bytes = model.to_bytes();
    let back = BodyModel::from_bytes(&bytes).expect("round trip");
    assert_eq!(back.template, model.template);
    assert_eq!(back.skin, model.skin);
    assert_eq!(back.targets, model.targets);
    // Truncated: a clear error, no panic.
    let raw = bodyshape_geometry::binio::gunzip(&bytes).expect("gzip");
    let gz = bodyshape_geometry::binio::gzip;
    let err = BodyModel::from_bytes(&gz(&raw[..raw.len() / 2])).expect_err("truncated");
    assert!(err.to_string().contains("truncated"), "{err}");
    let mut other_version = raw.clone();
    other_version[8] = 99;
    let err = BodyModel::from_bytes(&gz(&other_version)).expect_err("version");
    assert!(err.to_string().contains("version 99"), "{err}");
    assert!(BodyModel::from_bytes(b"not gzip at all").is_err());
}
