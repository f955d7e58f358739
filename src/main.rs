fn main() {
    std::process::exit(posedb::cli::main());
}
