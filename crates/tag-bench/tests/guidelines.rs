//! The `guidelines` reading of Table IV is what the appendix rules choose from the committed tables
//! (`data/guidelines/`), and `docs/guidelines.md` shows those tables as they are.

use std::path::{Path, PathBuf};

use tag_bench::guidelines::{DatasetSizeTable, TgpTable, load, table_path};
use tag_bench::reading::Reading;
use tag_envs::Demonstrations;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

#[test]
fn the_guidelines_reading_is_what_the_committed_tables_choose() {
    let r = root();
    let reading = Reading::load(&r, "guidelines").unwrap();
    let doc = std::fs::read_to_string(r.join("docs/guidelines.md")).unwrap();
    for env in ["delayed-hopper", "delayed-walker2d", "delayed-halfcheetah"] {
        let a: DatasetSizeTable = load(&table_path(&r, env, "dataset-size")).unwrap();
        let c: TgpTable = load(&table_path(&r, env, "t-gp")).unwrap();
        assert_eq!(a.env, env);
        assert_eq!(c.env, env);
        // Appendix A's rule picks the row; Appendix C ran on that row's teacher.
        let row = a.chosen().unwrap();
        assert_eq!(
            (c.way, c.m, c.pairs, c.local),
            (row.way, row.m, row.pairs, row.local),
            "{env}: Appendix C ran on another row than Appendix A chose"
        );
        // The reading holds the choice: the row's demonstrations, its GP, and Appendix C's T_gp (the paper's
        // where Appendix C gives none).
        let rr = reading
            .rows
            .get(env)
            .unwrap_or_else(|| panic!("{env}: no row"));
        assert_eq!(rr.t_gp, Some(c.chosen().unwrap_or(a.t_gp)), "{env}");
        assert_eq!(rr.local_gp.is_some(), row.local, "{env}");
        let path = rr.demos.as_ref().expect("the row names its demonstrations");
        let demos = Demonstrations::load(&r.join(path)).unwrap();
        assert_eq!(
            (demos.len(), demos.episodes.len()),
            (row.pairs, row.episodes),
            "{env}: {path}"
        );
        // docs/guidelines.md shows the committed tables as the code renders them.
        assert!(
            doc.contains(&a.markdown()),
            "{env}: Appendix A table out of date in docs/guidelines.md"
        );
        assert!(
            doc.contains(&c.markdown()),
            "{env}: Appendix C table out of date in docs/guidelines.md"
        );
    }
}
