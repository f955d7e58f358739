// Median span fractions over the distinct rigs (by joint count + name of root).
use posedb::clip::Clip;
use std::collections::BTreeMap;
fn main() {
    let mut rigs: BTreeMap<String, [Vec<f32>; 6]> = BTreeMap::new();
    for a in std::env::args().skip(1) {
        let Ok(c) = Clip::open(std::path::Path::new(&a)) else {
            continue;
        };
        if c.frame_count() < 10 {
            continue;
        }
        let key = format!(
            "{}-{}",
            c.bvh.hierarchy.nodes.len(),
            c.bvh.hierarchy.nodes[0].name
        );
        if rigs.contains_key(&key) {
            continue;
        }
        let mut acc: [Vec<Vec<f32>>; 6] = Default::default();
        for f in (0..c.frame_count()).step_by(5) {
            let sp = c.describer.span_fractions(&c.positions(f));
            for g in 0..6 {
                acc[g].push(sp[g].clone());
            }
        }
        let med: [Vec<f32>; 6] = std::array::from_fn(|g| {
            let n = acc[g][0].len();
            (0..n)
                .map(|k| {
                    let mut v: Vec<f32> = acc[g].iter().map(|x| x[k]).collect();
                    v.sort_by(f32::total_cmp);
                    v[v.len() / 2]
                })
                .collect()
        });
        println!("{key:30} {:.3?}", med);
        rigs.insert(key, med);
    }
    let all: [Vec<f32>; 6] = std::array::from_fn(|g| {
        let n = rigs.values().next().unwrap()[g].len();
        (0..n)
            .map(|k| {
                let mut v: Vec<f32> = rigs.values().map(|x| x[g][k]).collect();
                v.sort_by(f32::total_cmp);
                v[v.len() / 2]
            })
            .collect()
    });
    println!("MEDIAN over {} rigs: {:.3?}", rigs.len(), all);
}
