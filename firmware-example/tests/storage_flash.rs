//! Settings and φ̂ in NOR flash: the image round-trips bit for bit; a corrupt, foreign,
//! other-version or other-arm image is refused with its reason; a save cut by a power loss
//! at any byte or erase of its work leaves the previous image (or the new one) loadable;
//! the pages are used in turn.

use firmware_example::protocol::messages::{
    GainSettings, Settings, StorageFailure, SubTaskSpec, TrajectorySpec,
};
use firmware_example::storage::image::{FORMAT_VERSION, MAGIC};
use firmware_example::storage::ram::RamFlash;
use firmware_example::storage::{FlashStore, Image, ParameterStore, MAX_IMAGE};
use proptest::prelude::*;

const PAGE: usize = 1024;
type Flash = RamFlash<Vec<u8>, PAGE>;
const ARM: u32 = 0x00C0_FFEE;

fn image(k: u32) -> Image {
    let x = k as f32;
    Image {
        settings: Settings {
            gains: GainSettings {
                alpha: [10.0 + x, 10.0],
                k_r: [20.0, 20.0 - x * 1e-3, 20.0],
                k_s: 5.0,
            },
            torque_limit: [90.0, 90.0, 90.0 - x * 1e-2],
            subtask: SubTaskSpec::JointTarget {
                joint: 2,
                target: 1.0 + x * 1e-3,
            },
            trajectory: TrajectorySpec::Circle {
                center: [0.5, 0.5],
                radius: 0.1,
                angular_rate: 1.0,
                ramp_rate: 0.3,
                lead_in: 2.0,
            },
        },
        parameters: core::array::from_fn(|i| {
            f32::from_bits(0x3F80_0000 ^ (k.wrapping_mul(2654435761) >> (i % 9)))
        }),
    }
}

fn bits(i: &Image) -> (Vec<u32>, Settings) {
    (i.parameters.iter().map(|p| p.to_bits()).collect(), i.settings)
}

fn store(pages: usize) -> FlashStore<Flash> {
    FlashStore::new(
        RamFlash::new(vec![0xFF; pages * PAGE]),
        0..(pages * PAGE) as u32,
        ARM,
    )
    .expect("layout")
}

fn f() -> impl Strategy<Value = f32> {
    any::<u32>().prop_map(f32::from_bits)
}

proptest! {
    #[test]
    fn the_image_round_trips_bit_for_bit(p in proptest::array::uniform12(f()), a in f(), t in f(), joint in any::<u8>()) {
        let mut i = image(3);
        i.parameters = p;
        i.settings.gains.alpha[1] = a;
        i.settings.subtask = SubTaskSpec::JointTarget { joint, target: t };
        let mut out = [0u8; MAX_IMAGE];
        let n = i.encode(ARM, &mut out).unwrap();
        let back = Image::decode(&out[..n], ARM).unwrap();
        prop_assert_eq!(back.parameters.map(f32::to_bits), p.map(f32::to_bits));
        let mut again = [0u8; MAX_IMAGE];
        let m = back.encode(ARM, &mut again).unwrap();
        prop_assert_eq!(&again[..m], &out[..n]);
    }
}

#[test]
fn a_corrupt_foreign_or_other_image_is_refused_with_its_reason() {
    let mut out = [0u8; MAX_IMAGE];
    let n = image(1).encode(ARM, &mut out).unwrap();
    let good = &out[..n];
    assert_eq!(Image::decode(good, ARM).map(|i| bits(&i)), Ok(bits(&image(1))));
    assert_eq!(
        Image::decode(good, ARM + 1).err(),
        Some(StorageFailure::OtherArm { found: ARM })
    );
    let mut foreign = good.to_vec();
    foreign[..4].copy_from_slice(b"ODRV");
    assert_eq!(Image::decode(&foreign, ARM).err(), Some(StorageFailure::Foreign));
    let mut newer = good.to_vec();
    newer[4..6].copy_from_slice(&(FORMAT_VERSION + 1).to_le_bytes());
    assert_eq!(
        Image::decode(&newer, ARM).err(),
        Some(StorageFailure::Version {
            found: FORMAT_VERSION + 1
        })
    );
    // Every single-bit error after the header is caught by the CRC (or the length).
    for i in 6..n {
        for bit in 0..8 {
            let mut bad = good.to_vec();
            bad[i] ^= 1 << bit;
            let e = Image::decode(&bad, ARM).err();
            assert!(
                matches!(e, Some(StorageFailure::Checksum)),
                "byte {i} bit {bit}: {e:?}"
            );
        }
    }
    for len in 0..n {
        assert!(Image::decode(&good[..len], ARM).is_err(), "cut at {len}");
    }
    assert_eq!(&good[..4], &MAGIC);
}

#[test]
fn save_then_load_and_an_empty_flash_says_so() {
    let mut s = store(2);
    assert_eq!(s.load().err(), Some(StorageFailure::Empty));
    s.save(&image(7)).unwrap();
    assert_eq!(s.load().map(|i| bits(&i)), Ok(bits(&image(7))));
    // Another arm's build on the same flash refuses it.
    let mut other = FlashStore::new(s.into_flash(), 0..(2 * PAGE) as u32, ARM ^ 1).unwrap();
    assert!(matches!(other.load(), Err(StorageFailure::OtherArm { .. })));
}

#[test]
fn many_saves_wear_the_pages_evenly() {
    let mut s = store(4);
    let mut erases = [0u32; 4];
    let mut before = s.flash_mut().bytes().to_vec();
    for k in 0..2000 {
        s.save(&image(k)).unwrap();
        let now = s.flash_mut().bytes().to_vec();
        for (p, e) in erases.iter_mut().enumerate() {
            let page = p * PAGE..(p + 1) * PAGE;
            // An erase shows as a byte going from written back to 0xFF.
            if before[page.clone()]
                .iter()
                .zip(&now[page])
                .any(|(b, a)| *b != 0xFF && *a == 0xFF)
            {
                *e += 1;
            }
        }
        before = now;
        if k % 97 == 0 {
            assert_eq!(s.load().map(|i| bits(&i)), Ok(bits(&image(k))));
        }
    }
    assert_eq!(s.load().map(|i| bits(&i)), Ok(bits(&image(1999))));
    eprintln!("2000 saves on 4 pages of {PAGE} B: erases per page {erases:?}");
    let (lo, hi) = (erases.iter().min().unwrap(), erases.iter().max().unwrap());
    assert!(*lo > 0 && hi - lo <= 1, "{erases:?}");
}

/// The power fails at every unit of work (each byte programmed, each page erased) of each
/// of 40 consecutive saves on two 1 KB pages, so the cuts also fall into page switches and
/// into the garbage collection that moves the live image to a fresh page. After every cut
/// the last completed save (or the interrupted one, if it got far enough) loads, bit for
/// bit, and the next save succeeds.
#[test]
fn a_save_cut_at_every_write_boundary_leaves_the_previous_image() {
    let mut s = store(2);
    s.save(&image(0)).unwrap();
    let (mut cuts, mut old, mut new) = (0u32, 0u32, 0u32);
    for k in 1..=40u32 {
        let start = s.flash_mut().clone();
        let units = {
            let mut probe = FlashStore::new(start.clone(), 0..(2 * PAGE) as u32, ARM).unwrap();
            let w0 = probe.flash_mut().work;
            probe.save(&image(k)).unwrap();
            probe.flash_mut().work - w0
        };
        for cut in 0..units {
            let mut flash = start.clone();
            flash.cut_after(cut);
            let mut torn = FlashStore::new(flash, 0..(2 * PAGE) as u32, ARM).unwrap();
            assert!(torn.save(&image(k)).is_err(), "save {k} cut at {cut} of {units}");
            assert!(torn.flash_mut().power_lost());
            // Reboot.
            torn.flash_mut().restore_power();
            let loaded = torn.load().map(|i| bits(&i));
            if loaded == Ok(bits(&image(k - 1))) {
                old += 1;
            } else if loaded == Ok(bits(&image(k))) {
                new += 1;
            } else {
                panic!("save {k} cut at unit {cut} of {units}: loaded {loaded:?}");
            }
            // The next save goes through, and is what loads.
            torn.save(&image(k + 1000)).unwrap();
            assert_eq!(torn.load().map(|i| bits(&i)), Ok(bits(&image(k + 1000))));
            cuts += 1;
        }
        s.save(&image(k)).unwrap();
    }
    eprintln!("{cuts} power cuts in 40 saves: previous image loaded {old} times, new {new} times, never anything else");
    assert!(cuts > 40 * (MAX_IMAGE as u32 / 2));
}

/// Every single byte of a used region corrupted in turn: a load returns the latest image,
/// an older one, or an error, and never a corrupt image.
#[test]
fn a_corrupt_byte_anywhere_never_loads_a_wrong_image() {
    let mut s = store(2);
    for k in 0..10 {
        s.save(&image(k)).unwrap();
    }
    let good = s.flash_mut().clone();
    let (mut latest, mut older, mut refused) = (0, 0, 0);
    for i in 0..2 * PAGE {
        let mut flash = good.clone();
        flash.bytes_mut()[i] ^= 0x5A;
        let mut c = FlashStore::new(flash, 0..(2 * PAGE) as u32, ARM).unwrap();
        match c.load() {
            Ok(img) if bits(&img) == bits(&image(9)) => latest += 1,
            Ok(img) if (0..9).any(|k| bits(&img) == bits(&image(k))) => older += 1,
            Ok(img) => panic!("byte {i}: a wrong image loaded: {img:?}"),
            Err(_) => refused += 1,
        }
    }
    eprintln!(
        "one corrupt byte at each of {} offsets: latest {latest}, an older image {older}, refused {refused}",
        2 * PAGE
    );
}

#[test]
fn random_bytes_are_refused_and_a_save_recovers_the_region() {
    let mut s = store(2);
    let mut seed = 0xACE1u32;
    for b in s.flash_mut().bytes_mut() {
        seed ^= seed << 13;
        seed ^= seed >> 17;
        seed ^= seed << 5;
        *b = seed as u8;
    }
    let e = s.load().err();
    eprintln!("random region: {e:?}");
    assert_eq!(e, Some(StorageFailure::Foreign));
    s.save(&image(5)).unwrap();
    assert_eq!(s.load().map(|i| bits(&i)), Ok(bits(&image(5))));
}

/// The largest settings (a Fourier trajectory and a joint-limit band) fit the image and
/// survive a save and a load bit for bit.
#[test]
fn an_image_with_a_fourier_trajectory_saves_and_loads() {
    let mut i = image(5);
    i.settings.subtask = SubTaskSpec::JointLimitBand {
        lower: [-1.0, 0.1, 0.2],
        upper: [1.0, 2.0, 2.1],
    };
    i.settings.trajectory = TrajectorySpec::Fourier {
        center: [0.54, 0.5],
        base_frequency: 0.628,
        sine: [
            [0.01, -0.25],
            [0.07, 0.04],
            [-0.02, 0.08],
            [0.04, 0.001],
            [-0.0002, 0.03],
        ],
        cosine: [
            [0.015, 0.21],
            [-0.11, 0.10],
            [0.04, -0.09],
            [-0.03, 0.07],
            [-0.10, -0.04],
        ],
        ramp_rate: 1.0,
        lead_in: 2.0,
    };
    let mut out = [0u8; MAX_IMAGE];
    let n = i.encode(ARM, &mut out).unwrap();
    eprintln!("image with a Fourier trajectory and a band: {n} bytes (buffer {MAX_IMAGE})");
    assert_eq!(Image::decode(&out[..n], ARM).map(|b| bits(&b)), Ok(bits(&i)));
    let mut s = store(2);
    s.save(&image(1)).unwrap();
    s.save(&i).unwrap();
    assert_eq!(s.load().map(|b| bits(&b)), Ok(bits(&i)));
}

/// An image as format version 1 wrote it before the Fourier trajectory was added (image(1):
/// a circle and a joint target) still loads: the new variant came last, so the circle's
/// postcard number and the layout did not move.
#[test]
fn an_image_saved_before_the_fourier_trajectory_still_loads() {
    // Header, φ̂, then the settings from byte 60: gains, torque limits, `00 02 …` the joint
    // target, `00 …` the circle (variant 0), then the CRC.
    const SAVED: &str = concat!(
        "4153433101008300eeffc000b179b7a1d8bc9b706cde0d1836ef462c9b776336cdbb713be6ddf83df36ebc3e",
        "79371e3fb179b7a1d8bc9b706cde0d1800003041000020410000a041f4fd9f410000a0410000a0400000b442",
        "0000b442e1fab3420002c520803f000000003f0000003fcdcccc3d0000803f9a99993e00000040f285b2a4",
    );
    let bytes: Vec<u8> = (0..SAVED.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&SAVED[i..i + 2], 16).unwrap())
        .collect();
    let mut out = [0u8; MAX_IMAGE];
    let n = image(1).encode(ARM, &mut out).unwrap();
    let hex: String = out[..n].iter().map(|b| format!("{b:02x}")).collect();
    assert_eq!(hex, SAVED, "this build writes image(1) as");
    assert_eq!(Image::decode(&bytes, ARM).map(|i| bits(&i)), Ok(bits(&image(1))));
}
