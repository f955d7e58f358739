fn main() {
    for a in std::env::args().skip(1) {
        let Ok(b) = posedb::bvh::read_file(std::path::Path::new(&a)) else { continue };
        let Ok(an) = posedb::skeleton::analyse(&b) else { continue };
        println!("{:.3?} {:.2?} {}", an.length_fraction, an.attach_fraction, a.rsplit('/').next().unwrap());
    }
}
