//! Variation on the shared capture: the Bandai Namco walks (one content, many styles) give a mean
//! walk and its spread; samples are repeatable per seed, amount 0 is the mean, and a sample stays
//! a plausible body (finite, pelvis at a walking height). Skips when the data is absent (fails
//! under CI=true).

use ekonte_motion::variation::{VariationModel, VariationSpec};
use ekonte_motion::{Clip, Joint};

#[test]
fn bandai_walk_styles_give_a_mean_and_a_spread_to_sample_from() {
    let Some(files) = ekonte_motion::testdata::bandai_bvh_files() else {
        return;
    };
    let walks: Vec<Clip> = files
        .iter()
        .filter(|f| f.to_string_lossy().contains("dataset-1_walk_"))
        .take(6)
        .map(|f| {
            ekonte_motion::retarget::read_bvh_file(f)
                .expect("shared walk imports")
                .0
        })
        .collect();
    assert!(walks.len() >= 3, "expected Bandai walks");
    let model = VariationModel::fit(&walks).unwrap();
    let mean_len = walks.iter().map(|c| c.poses.len()).sum::<usize>() as f64 / walks.len() as f64;
    assert!((model.frames() as f64 - mean_len).abs() <= 1.0);
    assert!(!model.sigmas.is_empty() && model.sigmas.len() < walks.len());
    let mean = model
        .sample(VariationSpec {
            seed: 1,
            amount: 0.0,
        })
        .unwrap();
    let again = model
        .sample(VariationSpec {
            seed: 99,
            amount: 0.0,
        })
        .unwrap();
    assert_eq!(
        mean.poses, again.poses,
        "amount 0 is the mean whatever the seed"
    );
    let a = model
        .sample(VariationSpec {
            seed: 4,
            amount: 1.0,
        })
        .unwrap();
    let b = model
        .sample(VariationSpec {
            seed: 4,
            amount: 1.0,
        })
        .unwrap();
    assert_eq!(a.poses, b.poses, "same seed, same motion");
    let pos = a.positions();
    let mean_pos = mean.positions();
    let differs: f64 = pos
        .iter()
        .zip(&mean_pos)
        .map(|(p, m)| p.root_relative().mean_distance(&m.root_relative()))
        .sum::<f64>()
        / pos.len() as f64;
    assert!(
        differs > 0.005,
        "a sample at amount 1 is the mean ({differs} m)"
    );
    for p in &pos {
        assert!(p.is_finite());
        let h = p.get(Joint::Pelvis).y;
        assert!((0.5..1.5).contains(&h), "pelvis at {h} m");
    }
}
