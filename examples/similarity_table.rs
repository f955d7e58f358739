//! Regenerates `descriptor::similarity`'s tables: distances of random pairs
//! of frames of two different clips (each clip equally likely, every rig of
//! the folder; two files of one capture, INDEX.txt's pairs, never paired),
//! per form, at the tables' shares.
//!
//! cargo run --release --example similarity_table -- ../shared/data/bvh [PAIRS]
//!
//! prints each table as the Rust constant it replaces (then `cargo fmt`).
use posedb::align::{CompareOptions, compare};
use posedb::descriptor::Form;
use posedb::descriptor::similarity::SHARES;
use posedb::variants::Rng;
use rayon::prelude::*;
use std::path::Path;

fn main() {
    let dir = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "../shared/data/bvh".into());
    let pairs: usize = std::env::args()
        .nth(2)
        .and_then(|s| s.parse().ok())
        .unwrap_or(2_000_000);
    let (srcs, _) = posedb::eval::sources(Path::new(&dir));
    let clips: Vec<_> = srcs.iter().map(|s| &s.clip).collect();
    eprintln!("{} clips", clips.len());
    let same: Vec<(String, String)> = posedb::eval::index_pairs()
        .into_iter()
        .flat_map(|p| {
            [
                (p.a.to_string(), p.b.to_string()),
                (p.b.to_string(), p.a.to_string()),
            ]
        })
        .collect();
    let related = |a: usize, b: usize| {
        let (x, y) = (&srcs[a].name, &srcs[b].name);
        same.iter().any(|(p, q)| p == x && q == y)
    };
    let mut rng = Rng::new(0x51A1);
    let mut picks: Vec<(usize, usize, usize, usize)> = Vec::with_capacity(pairs);
    while picks.len() < pairs {
        {
            let a = (rng.next_u64() % clips.len() as u64) as usize;
            let mut b = (rng.next_u64() % (clips.len() as u64 - 1)) as usize;
            if b >= a {
                b += 1;
            }
            if related(a, b) {
                continue;
            }
            let fa = (rng.next_u64() % clips[a].frame_count() as u64) as usize;
            let fb = (rng.next_u64() % clips[b].frame_count() as u64) as usize;
            picks.push((a, fa, b, fb));
        }
    }
    let opts = CompareOptions::default();
    for form in Form::ALL {
        let mut d: Vec<f32> = picks
            .par_iter()
            .map(|&(a, fa, b, fb)| {
                compare(&clips[a].cloud(fa, form), &clips[b].cloud(fb, form), &opts).distance
            })
            .collect();
        d.sort_by(f32::total_cmp);
        let q: Vec<String> = SHARES
            .iter()
            .map(|&s| format!("{:.4}", d[((d.len() - 1) as f32 * s).round() as usize]))
            .collect();
        // Ready to replace the table in src/descriptor/similarity.rs.
        println!("// {}: {} pairs", form.name(), d.len());
        println!(
            "pub const {}_TABLE: [f32; N] = [{}];",
            form.name().to_uppercase(),
            q.join(", ")
        );
    }
}
