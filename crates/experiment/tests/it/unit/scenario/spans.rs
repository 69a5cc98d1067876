use experiment::scenario::spans::*;
use toml::de::DeTable;

const DOC: &str = "name = \"a\"\n[controller.law]\nk_c = 10.0\nk_e = [1.0, 2.0]\n";

#[test]
fn paths_and_lines_round_trip() {
    let root = DeTable::parse(DOC).expect("valid");
    let k_c = DOC.find("10.0").expect("present");
    assert_eq!(dotted(&path_at(&root, k_c)), "controller.law.k_c");
    let second = DOC.find("2.0").expect("present");
    assert_eq!(dotted(&path_at(&root, second)), "controller.law.k_e.2");
    let path = vec![
        Segment::Key("controller".into()),
        Segment::Key("law".into()),
        Segment::Key("k_e".into()),
    ];
    assert_eq!(line_of(DOC, &root, &path), Some(4));
    assert_eq!(line_col(DOC, 0), (1, 1));
    assert_eq!(line_col(DOC, DOC.find("k_c").expect("present")), (3, 1));
}
