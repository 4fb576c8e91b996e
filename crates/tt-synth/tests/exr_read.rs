//! Every file of a `tt synth coins` half-float EXR folder (the load bench's folder: 128², the paper's 37 views ×
//! 21 lights, PIZ and ZIP) reads through `tt_io::dataset::read_image` to the same bits as the exr crate's own
//! whole-image read.

use exr::prelude::*;
use tt_io::write::{ExrCompression, ImageFileFormat};
use tt_synth::{paper_directions, write_set, Preset, Synth, SynthOptions, WriteOptions, DEFAULT_SEED};

#[test]
fn synth_exr_folder_reads_as_the_exr_crate_reads_it() {
    let tmp = tempfile::tempdir().unwrap();
    let synth = Synth::new(SynthOptions { preset: Preset::Coins, res: 128, seed: DEFAULT_SEED }).unwrap();
    let (views, lights) = paper_directions();
    for compression in [ExrCompression::Piz, ExrCompression::Zip] {
        let dir = tmp.path().join(format!("{compression:?}"));
        let opts = WriteOptions {
            format: ImageFileFormat::ExrHalf { compression },
            ..WriteOptions::new(views.clone(), lights.clone())
        };
        write_set(&synth, &dir, &opts).unwrap();
        // The images lie one folder down (one folder per view).
        let mut files: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.is_dir())
            .flat_map(|d| std::fs::read_dir(d).unwrap().map(|e| e.unwrap().path()))
            .filter(|p| p.extension().is_some_and(|e| e == "exr"))
            .collect();
        files.sort();
        assert_eq!(files.len(), views.len() * lights.len());
        for file in &files {
            let (_, got) = tt_io::dataset::read_image(file, false, &Default::default()).unwrap();
            let image = read_first_flat_layer_from_file(file).unwrap();
            let list = &image.layer_data.channel_data.list;
            let find = |n: &str| list.iter().position(|c| c.name.to_string() == n).unwrap();
            let want: Vec<Vec<f32>> =
                ["R", "G", "B"].iter().map(|n| list[find(n)].sample_data.values_as_f32().collect()).collect();
            assert_eq!(got.len(), 3 * want[0].len(), "{file:?}");
            for (p, px) in got.chunks_exact(3).enumerate() {
                for c in 0..3 {
                    assert_eq!(px[c].to_bits(), want[c][p].to_bits(), "{file:?} pixel {p} channel {c}");
                }
            }
        }
    }
}
