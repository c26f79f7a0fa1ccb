//! Writes the scenes of the habitat MOVE_FORWARD parity test as OBJ files for the C++ reference
//! harness: `cargo run --release --example habitat_step_scenes -- DIR` (see
//! `scripts/habitat-step/README.md`).

#[path = "../tests/it/support/step_scenes.rs"]
mod step_scenes;

fn main() {
    let Some(dir) = std::env::args().nth(1) else {
        eprintln!("usage: habitat_step_scenes DIR");
        std::process::exit(2);
    };
    let dir = std::path::PathBuf::from(dir);
    if let Err(e) = std::fs::create_dir_all(&dir) {
        eprintln!("cannot create {}: {e}", dir.display());
        std::process::exit(1);
    }
    for (name, mesh) in step_scenes::step_scenes() {
        let path = dir.join(format!("{name}.obj"));
        if let Err(e) = std::fs::write(&path, step_scenes::recast_obj(&mesh)) {
            eprintln!("cannot write {}: {e}", path.display());
            std::process::exit(1);
        }
        println!("{} ({} triangles)", path.display(), mesh.triangles.len());
    }
}
