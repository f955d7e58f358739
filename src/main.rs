use posedb::skeleton::{name_side, Group};
fn main() {
    for a in std::env::args().skip(1) {
        let p = std::path::Path::new(&a);
        let Ok(b) = posedb::bvh::read_file(p) else { continue };
        let Ok(an) = posedb::skeleton::analyse(&b) else { continue };
        let mut bad = Vec::new();
        for (i, n) in b.hierarchy.nodes.iter().enumerate() {
            if n.end_site { continue; }
            let g = an.groups[i];
            let lname = n.name.to_ascii_lowercase();
            let side = name_side(&n.name);
            let want_left = match g { Group::LeftLeg | Group::LeftArm => Some(true), Group::RightLeg | Group::RightArm => Some(false), _ => None };
            if let (Some(s), Some(w)) = (side, want_left) { if s != w { bad.push(format!("{}:{}", n.name, g)); } }
            if side.is_some() && g == Group::Spine && !lname.contains("eye") && !lname.contains("clav") && !lname.contains("collar") && !lname.contains("shoulder") && !lname.contains("hipjoint") { bad.push(format!("{}:{}", n.name, g)); }
        }
        println!("{} {} {:?} {}", if bad.is_empty() {"OK "} else {"BAD"}, a, an.side_cue, bad.iter().take(6).cloned().collect::<Vec<_>>().join(" "));
    }
}
