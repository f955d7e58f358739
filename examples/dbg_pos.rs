fn main() {
    let a: Vec<String> = std::env::args().collect();
    let b = posedb::bvh::read_file(std::path::Path::new(&a[1])).unwrap();
    let k = posedb::kinematics::Kinematics::for_motion(&b.hierarchy, &b.motion);
    let f: usize = a[2].parse().unwrap();
    let mut p = Vec::new();
    k.positions(b.motion.frame(f), &mut p);
    for (i, n) in b.hierarchy.nodes.iter().enumerate() {
        if a[3..].iter().any(|x| n.name.contains(x.as_str())) { println!("{:20} {:.2}", n.name, p[i]); }
    }
}
