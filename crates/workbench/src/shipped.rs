//! The project's data files compiled into the library, so that a binary
//! copied anywhere (as `cargo install` leaves it) still has its defaults: the
//! four task scenes, the two targets, the tilt networks, the PUMA 260's
//! URDF, and the UR5e's and the FR3's URDFs and robot files. Each file is the one in the repository at build time, under the
//! same relative path; a file on disk always takes precedence where a
//! command is given a path.
//!
//! Names: a scene is `task1`..`task4` (scenes/taskN.toml), a target `star`
//! or `whale` (scenes/targets/NAME.poly), a network `star`, `whale`,
//! `star_paper` or `whale_paper` (scenes/nets/NAME.json).

/// Every shipped file: (path relative to the repository root, contents).
pub const FILES: &[(&str, &str)] = &[
    ("scenes/task1.toml", include_str!("../../../scenes/task1.toml")),
    ("scenes/task2.toml", include_str!("../../../scenes/task2.toml")),
    ("scenes/task3.toml", include_str!("../../../scenes/task3.toml")),
    ("scenes/task4.toml", include_str!("../../../scenes/task4.toml")),
    ("scenes/targets/star.poly", include_str!("../../../scenes/targets/star.poly")),
    ("scenes/targets/whale.poly", include_str!("../../../scenes/targets/whale.poly")),
    ("scenes/nets/star.json", include_str!("../../../scenes/nets/star.json")),
    ("scenes/nets/whale.json", include_str!("../../../scenes/nets/whale.json")),
    ("scenes/nets/star_paper.json", include_str!("../../../scenes/nets/star_paper.json")),
    ("scenes/nets/whale_paper.json", include_str!("../../../scenes/nets/whale_paper.json")),
    ("robots/puma260.urdf", include_str!("../../../robots/puma260.urdf")),
    ("robots/ur5e.urdf", include_str!("../../../robots/ur5e.urdf")),
    ("robots/ur5e.toml", include_str!("../../../robots/ur5e.toml")),
    ("robots/fr3.urdf", include_str!("../../../robots/fr3.urdf")),
    ("robots/fr3.toml", include_str!("../../../robots/fr3.toml")),
];

/// The names of the shipped robots: the PUMA 260 the tasks place in their
/// own `[robot]` tables, and the arms of `robots/NAME.toml` ([`crate::robots`]).
pub const ROBOTS: [&str; 3] = ["puma260", "ur5e", "fr3"];

/// The names of the shipped scenes.
pub const SCENES: [&str; 4] = ["task1", "task2", "task3", "task4"];

/// The names of the shipped networks.
pub const NETS: [&str; 4] = ["star", "whale", "star_paper", "whale_paper"];

/// The shipped file at `path` (relative to the repository root, `/`-separated).
pub fn file(path: &str) -> Option<&'static str> {
    FILES.iter().find(|(p, _)| *p == path).map(|(_, text)| *text)
}

/// The text of the shipped scene `name` (`task1`..`task4`) and its path.
pub fn scene(name: &str) -> Option<(&'static str, &'static str)> {
    let path = match name {
        "task1" => "scenes/task1.toml",
        "task2" => "scenes/task2.toml",
        "task3" => "scenes/task3.toml",
        "task4" => "scenes/task4.toml",
        _ => return None,
    };
    file(path).map(|t| (path, t))
}

/// The text of the shipped network `name` ([`NETS`]) and its path.
pub fn net(name: &str) -> Option<(String, &'static str)> {
    if !NETS.contains(&name) {
        return None;
    }
    let path = format!("scenes/nets/{name}.json");
    file(&path).map(|t| (path, t))
}

/// Joins a relative reference `rel` onto the shipped directory `dir` and
/// removes `.` and `..` lexically (`scenes` + `../robots/x.urdf` is
/// `robots/x.urdf`); `None` when it climbs above the root or is absolute.
pub fn resolve(dir: &str, rel: &str) -> Option<String> {
    if rel.starts_with('/') {
        return None;
    }
    let mut parts: Vec<&str> = dir.split('/').filter(|p| !p.is_empty() && *p != ".").collect();
    for p in rel.split('/') {
        match p {
            "" | "." => {}
            ".." => {
                parts.pop()?;
            }
            p => parts.push(p),
        }
    }
    Some(parts.join("/"))
}

/// The built-in name that `spec` stands for: a spec with no directory and
/// no extension that names no file. A file always takes precedence, and a
/// path with a directory or an extension is always a file.
pub fn builtin_name(spec: &std::path::Path) -> Option<&str> {
    if spec.exists() || spec.extension().is_some() || spec.components().count() != 1 {
        return None;
    }
    spec.to_str()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_shipped_file_is_the_repositorys() {
        for (path, text) in FILES {
            let disk = std::fs::read_to_string(moment_servo_core::data_dir().join(path)).unwrap();
            assert_eq!(&disk, text, "{path}");
        }
    }

    #[test]
    fn names_resolve() {
        assert_eq!(scene("task3").unwrap().0, "scenes/task3.toml");
        assert!(scene("task5").is_none() && scene("scenes/task1.toml").is_none());
        assert!(net("whale").unwrap().1.starts_with('{'));
        assert!(net("nope").is_none());
        assert_eq!(resolve("scenes", "../robots/puma260.urdf").as_deref(), Some("robots/puma260.urdf"));
        assert_eq!(resolve("scenes", "./targets/star.poly").as_deref(), Some("scenes/targets/star.poly"));
        assert_eq!(resolve("scenes", "../../x"), None);
        assert_eq!(resolve("scenes", "/etc/passwd"), None);
    }
}
