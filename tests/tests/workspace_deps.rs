//! Every entry of the root `Cargo.toml`'s `[workspace.dependencies]` is used by
//! some member. cargo-machete (run by `.ci/run`) finds a member's unused
//! dependencies, but it reads members only, so an entry no member names any more
//! would stay in the root table unseen: this test is that half of the check
//! (issue 9, "no dead code").

use roam_tests::workspace_root;
use std::collections::BTreeSet;
use std::path::Path;
use toml::Table;

fn read_table(path: &Path) -> Table {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.parse().unwrap_or_else(|e| panic!("{}: not valid TOML: {e}", path.display()))
}

/// The dependency names of every dependency table in a member's manifest:
/// `[dependencies]`, `[dev-dependencies]`, `[build-dependencies]` and their
/// `[target.'cfg(…)'.*]` forms.
fn member_dependencies(manifest: &Table) -> BTreeSet<String> {
    const KINDS: [&str; 3] = ["dependencies", "dev-dependencies", "build-dependencies"];
    let mut tables: Vec<&Table> = KINDS.iter().filter_map(|k| manifest.get(*k)?.as_table()).collect();
    if let Some(targets) = manifest.get("target").and_then(|t| t.as_table()) {
        for target in targets.values().filter_map(|t| t.as_table()) {
            tables.extend(KINDS.iter().filter_map(|k| target.get(*k)?.as_table()));
        }
    }
    // A renamed dependency (`alias = { workspace = true, package = "…" }`) is not
    // allowed with `workspace = true` by cargo, so the key is the workspace name.
    tables.into_iter().flat_map(|t| t.keys().cloned()).collect()
}

#[test]
fn every_workspace_dependency_is_used_by_a_member() {
    let root_manifest = read_table(&workspace_root().join("Cargo.toml"));
    let workspace = root_manifest["workspace"].as_table().expect("[workspace] is a table");
    let declared: BTreeSet<String> = workspace["dependencies"]
        .as_table()
        .expect("[workspace.dependencies] is a table")
        .keys()
        .cloned()
        .collect();
    let members = workspace["members"].as_array().expect("workspace.members is an array");
    let mut used = BTreeSet::new();
    for member in members {
        let dir = member.as_str().expect("a member is a path string");
        used.extend(member_dependencies(&read_table(&workspace_root().join(dir).join("Cargo.toml"))));
    }
    let unused: Vec<&String> = declared.difference(&used).collect();
    assert!(
        unused.is_empty(),
        "Cargo.toml [workspace.dependencies] declares {unused:?}, which no member's Cargo.toml uses: remove them"
    );
}
