//! Property tests of the scene parser and the terrain-profile reader: random bytes and
//! random valid-looking scenes give a scene or an error, never a panic.
use proptest::prelude::*;
use runout::scene::{Scene, DEFAULT_SCENE};
use runout::terrain::Profile;

/// Values a scene key might wrongly get.
fn odd_value() -> impl Strategy<Value = String> {
    prop_oneof![
        any::<f64>().prop_map(|v| format!("{v:?}")),
        any::<i64>().prop_map(|v| v.to_string()),
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("-inf".to_string()),
        Just("\"text\"".to_string()),
        Just("[]".to_string()),
        Just("[1.0]".to_string()),
        Just("[1.0, 2.0, 3.0]".to_string()),
        Just("{}".to_string()),
        Just("true".to_string()),
        Just("".to_string()),
        "[ -~]{0,12}",
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, failure_persistence: None, .. ProptestConfig::default() })]

    #[test]
    fn random_bytes_never_panic_the_scene_parser(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
        let text = String::from_utf8_lossy(&bytes);
        let _ = Scene::from_str(&text, "fuzz.toml");
    }

    #[test]
    fn valid_looking_scenes_never_panic(line in 0usize..40, value in odd_value(), extra in "[a-z_]{1,10}") {
        // Replace the value on one `key = value` line of the default scene, or add a key.
        let lines: Vec<&str> = DEFAULT_SCENE.lines().collect();
        let mut out: Vec<String> = lines.iter().map(|s| s.to_string()).collect();
        let k = line % out.len();
        if let Some((key, _)) = lines[k].split_once('=') {
            out[k] = format!("{key}= {value}");
        } else {
            out.insert(k + 1, format!("{extra} = {value}"));
        }
        let _ = Scene::from_str(&out.join("\n"), "fuzz.toml");
    }

    #[test]
    fn random_profiles_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..300), points in proptest::collection::vec((any::<f64>(), any::<f64>()), 0..6)) {
        let dir = std::env::temp_dir().join(format!("runout-fuzz-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("p.csv");
        std::fs::write(&path, &bytes).unwrap();
        let _ = Profile::from_csv(&path);
        let csv: String = points.iter().map(|(x, z)| format!("{x},{z}\n")).collect();
        std::fs::write(&path, csv).unwrap();
        if let Ok(p) = Profile::from_csv(&path) {
            // A valid profile answers every query without panicking.
            let (a, b) = p.x_range();
            let _ = p.elevation(0.5 * (a + b));
            let _ = p.nearest(a, b);
        }
        let pts: Vec<[f64; 2]> = points.iter().map(|&(x, z)| [x, z]).collect();
        let _ = Profile::new(&pts, "inline");
    }
}
