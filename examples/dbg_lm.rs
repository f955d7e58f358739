fn main() {
    for a in std::env::args().skip(1) {
        let Ok(b) = posedb::bvh::read_file(std::path::Path::new(&a)) else { continue };
        let Ok(an) = posedb::skeleton::analyse(&b) else { continue };
        let nm = |i: usize| b.hierarchy.nodes[i].name.clone();
        let l: Vec<String> = an.landmarks[0].iter().map(|&i| nm(i)).collect();
        let r: Vec<String> = an.landmarks[2].iter().map(|&i| nm(i)).collect();
        let h: Vec<String> = an.landmarks[5].iter().chain(an.landmarks[4].iter()).map(|&i| nm(i)).collect();
        println!("{} | {} | {} | {}", a.rsplit('/').next().unwrap(), l.join(" "), r.join(" "), h.join(" "));
    }
}
