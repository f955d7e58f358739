//! What a similarity means: the similarity (the share of random pose pairs
//! of different clips farther apart) of the same pose on two rigs of
//! different families, of consecutive frames, and of random pairs.

use crate::Settings;
use crate::pairs::Retargeted;
use posedb::align::{CompareOptions, compare};
use posedb::descriptor::Form;
use posedb::eval::{Source, quantile};
use posedb::variants::Rng;
use serde::Serialize;

#[derive(Serialize, Clone, Debug, Default)]
pub struct Similarity {
    /// The same frame of a file and its retargeted copy: median and 10th
    /// percentile.
    pub partner_median: f64,
    pub partner_p10: f64,
    /// Frames 1/30 s apart in one clip.
    pub consecutive_median: f64,
    /// Random frames of two different clips.
    pub random_median: f64,
    pub random_p90: f64,
}

pub fn run(st: &Settings, srcs: &[Source], copies: &[Retargeted]) -> Similarity {
    let opts = CompareOptions::default();
    let sim = |a: &posedb::descriptor::Cloud, b: &posedb::descriptor::Cloud| {
        compare(a, b, &opts).similarity as f64
    };
    let mut rng = Rng::new(st.seed ^ 0x5111);
    let mut partner = Vec::new();
    for r in copies {
        let Some(s) = srcs.iter().find(|s| s.name == r.source) else {
            continue;
        };
        for _ in 0..20 {
            let f = (rng.next_u64() % s.clip.frame_count() as u64) as usize;
            partner.push(sim(
                &s.clip.cloud(f, Form::Directions),
                &r.copy.cloud(f, Form::Directions),
            ));
        }
    }
    let mut consecutive = Vec::new();
    for s in srcs {
        let step = ((1.0 / 30.0) / s.clip.bvh.motion.frame_time)
            .round()
            .max(1.0) as usize;
        if s.clip.frame_count() <= step {
            continue;
        }
        for _ in 0..10 {
            let f = (rng.next_u64() % (s.clip.frame_count() - step) as u64) as usize;
            consecutive.push(sim(
                &s.clip.cloud(f, Form::Directions),
                &s.clip.cloud(f + step, Form::Directions),
            ));
        }
    }
    let mut random = Vec::new();
    for _ in 0..20_000 {
        let a = (rng.next_u64() % srcs.len() as u64) as usize;
        let b = (rng.next_u64() % srcs.len() as u64) as usize;
        if a == b {
            continue;
        }
        let (ca, cb) = (&srcs[a].clip, &srcs[b].clip);
        let fa = (rng.next_u64() % ca.frame_count() as u64) as usize;
        let fb = (rng.next_u64() % cb.frame_count() as u64) as usize;
        random.push(sim(
            &ca.cloud(fa, Form::Directions),
            &cb.cloud(fb, Form::Directions),
        ));
    }
    Similarity {
        partner_median: quantile(&mut partner, 0.5),
        partner_p10: quantile(&mut partner, 0.1),
        consecutive_median: quantile(&mut consecutive, 0.5),
        random_median: quantile(&mut random, 0.5),
        random_p90: quantile(&mut random, 0.9),
    }
}
