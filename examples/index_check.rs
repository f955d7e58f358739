fn main() {
    let p = std::path::PathBuf::from(std::env::args().nth(1).unwrap());
    match posedb::index::load(&p) { Ok(Some(m)) => println!("ok gen {}", m.generation()), Ok(None) => println!("none"), Err(e) => println!("err {e}") }
}
