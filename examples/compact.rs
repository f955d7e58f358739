//! Compacts a store: cargo run --release --example compact -- STORE
fn main() -> Result<(), Box<dyn std::error::Error>> {
    let p = std::path::PathBuf::from(std::env::args().nth(1).ok_or("usage: compact STORE")?);
    let before = std::fs::metadata(&p)?.len();
    let t = std::time::Instant::now();
    let mut db = posedb::PoseDb::open(&p)?;
    let done = db.compact()?;
    drop(db);
    println!(
        "compacted: {done}; {before} -> {} bytes in {:.1} s",
        std::fs::metadata(&p)?.len(),
        t.elapsed().as_secs_f64()
    );
    Ok(())
}
