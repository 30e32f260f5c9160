//! Every reader on the real files of shared/data. The expected sums and voxel values were computed
//! independently with a NumPy script that decodes the raw bytes itself (gzip/zlib/base64/RLE and
//! byte order by hand), not with volstudio.

use crate::support::{assert_close, need_data, open, sum};
use volstudio::volume::{load, Endian, LoadOptions, RawOptions, Volume, VoxelType};

fn raw(ty: VoxelType, dims: &[usize], endian: Endian, spacing: Option<[f64; 3]>) -> LoadOptions {
    LoadOptions {
        raw: Some(RawOptions {
            voxel_type: ty,
            dims: dims.to_vec(),
            endian,
            spacing,
            skip: 0,
        }),
        ..Default::default()
    }
}

fn check(v: &Volume, dims: [usize; 3], ty: VoxelType, spacing: [f64; 3], total: f64, points: &[([usize; 3], f64)]) {
    assert_eq!(v.dims, dims, "{}: dims", v.name);
    assert_eq!(v.voxel_type(), ty, "{}: voxel type", v.name);
    for a in 0..3 {
        assert_close(v.spacing[a], spacing[a], 1e-5, &format!("{}: spacing[{a}]", v.name));
    }
    assert_close(
        sum(v),
        total,
        total.abs() * 1e-12 + 1e-9,
        &format!("{}: sum of samples", v.name),
    );
    for &([x, y, z], want) in points {
        assert_close(
            v.value(x, y, z, 0),
            want,
            1e-6,
            &format!("{}: voxel ({x},{y},{z})", v.name),
        );
    }
}

#[test]
fn stanford_cthead_big_endian_slice_stack_sorted_numerically() {
    let d = need_data!();
    let opt = raw(VoxelType::I16, &[256, 256], Endian::Big, Some([1.0, 1.0, 2.0]));
    let v = load(d.join("stanford_cthead").to_str().unwrap(), &opt).unwrap();
    check(
        &v,
        [256, 256, 113],
        VoxelType::I16,
        [1.0, 1.0, 2.0],
        2810724494.0,
        &[([128, 128, 56], 2322.0), ([100, 150, 20], 1066.0), ([0, 0, 0], 25.0)],
    );
    assert_eq!(
        (v.stats.min, v.stats.max),
        (0.0, 3272.0),
        "read as big-endian the range is 0…3272"
    );
    // A glob of the same files gives the same volume.
    let g = load(d.join("stanford_cthead/CThead.*").to_str().unwrap(), &opt).unwrap();
    assert_eq!(g.data, v.data);
}

#[test]
fn vtk_headsq_little_endian_slice_stack() {
    let d = need_data!();
    let v = load(
        d.join("vtk_headsq").to_str().unwrap(),
        &raw(VoxelType::U16, &[64, 64], Endian::Little, Some([3.2, 3.2, 1.5])),
    )
    .unwrap();
    check(
        &v,
        [64, 64, 93],
        VoxelType::U16,
        [3.2, 3.2, 1.5],
        193392317.0,
        &[([10, 20, 30], 861.0), ([31, 40, 25], 1083.0), ([0, 0, 0], 0.0)],
    );
}

#[test]
fn dicom_series_equals_headsq_voxel_for_voxel_once_ordered() {
    let d = need_data!();
    let dcm = open(d.join("slicer_cthead_dicom").to_str().unwrap());
    let hsq = load(
        d.join("vtk_headsq").to_str().unwrap(),
        &raw(VoxelType::U16, &[64, 64], Endian::Little, None),
    )
    .unwrap();
    assert_eq!(dcm.dims, [64, 64, 93]);
    assert_eq!(dcm.voxel_type(), VoxelType::I16, "PixelRepresentation 1: signed");
    assert_eq!(
        dcm.spacing,
        [3.2, 3.2, 1.5],
        "PixelSpacing 3.2\\3.2 and IPP z steps of 1.5"
    );
    assert_eq!(dcm.value_unit.as_deref(), Some("HU"));
    // Sorted by IPP along the normal (ascending z); instance n is quarter.(94-n).
    for z in 0..93 {
        for y in 0..64 {
            for x in 0..64 {
                assert_eq!(dcm.value(x, y, z, 0), hsq.value(x, y, 92 - z, 0), "voxel ({x},{y},{z})");
            }
        }
    }
    // Opening one file of the series reads the whole series.
    let one = open(d.join("slicer_cthead_dicom/CTHead1.dcm").to_str().unwrap());
    assert_eq!(one.data, dcm.data);
}

#[test]
fn dicom_4d_epi_series_equals_dcm2niix_reference_once_both_are_ras() {
    let d = need_data!();
    let dcm = open(d.join("dcmqa_ge_epi_dicom/dicom").to_str().unwrap());
    let nii = open(
        d.join("dcmqa_ge_epi_dicom/ref_dcm2niix/GE_Brain_Routine_2.nii")
            .to_str()
            .unwrap(),
    );
    assert_eq!(
        (dcm.dims, dcm.timesteps),
        ([64, 64, 8], 3),
        "24 files = 8 positions × 3 time points"
    );
    assert_eq!((nii.dims, nii.timesteps), ([64, 64, 8], 3));
    assert_close(dcm.time_step_s.unwrap(), 1.5, 1e-9, "TR");
    // The two files store rows in opposite orders; brought to RAS they hold the same voxels.
    let (a, b) = (dcm.reoriented_to_ras(), nii.reoriented_to_ras());
    assert_eq!(a.dims, b.dims);
    assert_eq!(
        a.data, b.data,
        "DICOM and the reference NIfTI differ voxel for voxel in RAS order"
    );
    for k in 0..3 {
        assert_close(a.origin[k], b.origin[k], 0.01, "origin of the first RAS voxel (mm)");
        assert_close(a.spacing[k], b.spacing[k], 1e-4, "spacing");
    }
    assert_close(sum(&a), 49510665.0, 0.0, "sum of all 3 timesteps");
}

#[test]
fn voreen_dat_walnut() {
    let d = need_data!();
    let v = open(d.join("voreen_walnut/walnut.dat").to_str().unwrap());
    check(
        &v,
        [128, 96, 114],
        VoxelType::U16,
        [1.0, 1.0, 1.0],
        2873024118.0,
        &[([10, 20, 30], 729.0), ([31, 40, 25], 444.0), ([0, 0, 0], 192.0)],
    );
}

#[test]
fn nrrd_detached_old_datafile_key_and_voreen_dat_agree() {
    let d = need_data!();
    let n = open(d.join("voreen_nucleon/nucleon.nrrd").to_str().unwrap());
    check(
        &n,
        [41, 41, 41],
        VoxelType::U8,
        [1.0; 3],
        2715326.0,
        &[([10, 20, 30], 117.0), ([31, 40, 25], 2.0)],
    );
    let v = open(d.join("voreen_nucleon/nucleon.dat").to_str().unwrap());
    assert_eq!(v.data, n.data);
}

#[test]
fn nrrd_4d_dwi_gzip_detached_list_axis_becomes_timesteps() {
    let d = need_data!();
    let v = open(d.join("slicer_dwi_nhdr/multishell-DWI-451dir.nhdr").to_str().unwrap());
    assert_eq!((v.dims, v.timesteps), ([7, 7, 2], 451));
    assert_eq!(v.voxel_type(), VoxelType::I16);
    assert_close(sum(&v), 2913063.0, 0.0, "sum");
    // The gradient axis is fastest in the file; here it is the timestep.
    assert_eq!(v.value(3, 4, 1, 10), 210.0);
    assert_eq!(v.value(6, 0, 0, 450), 23.0);
    // space directions: |(-2.49, 0.0015, 0.218)| = 2.5 mm; the first axis points left (RAS x < 0).
    assert_close(v.spacing[0], 2.5, 1e-6, "spacing from space directions");
    assert!(v.axes[0][0] < -0.99);
    assert_close(
        v.origin[0],
        9.190_097_570_916_366,
        1e-9,
        "space origin (RAS: as written)",
    );
}

#[test]
fn nifti_gzip_engine_bonsai_fuel_t1() {
    let d = need_data!();
    for (f, dims, total, p, val) in [
        (
            "vrd_engine/engine.nii.gz",
            [256, 256, 128],
            173590544.0,
            [128, 128, 64],
            136.0,
        ),
        (
            "vrd_bonsai/bonsai.nii.gz",
            [256, 256, 256],
            225901147.0,
            [128, 128, 128],
            69.0,
        ),
        ("vrd_fuel/fuel.nii.gz", [64, 33, 32], 509815.0, [32, 16, 16], 189.0),
        (
            "vrd_stroke_t1/T1.nii.gz",
            [124, 160, 140],
            123430146.0,
            [62, 80, 70],
            158.0,
        ),
    ] {
        let v = open(d.join(f).to_str().unwrap());
        check(&v, dims, VoxelType::U8, [1.0; 3], total, &[(p, val)]);
        assert_eq!(v.spacing_unit.as_deref(), Some("mm"), "{f}");
    }
}

#[test]
fn nifti_4d_uncompressed_siemens() {
    let d = need_data!();
    let v = open(
        d.join("dcmqa_siemens_fmri_4d/Siemens_fMRIcontin_30x30x36_4.nii")
            .to_str()
            .unwrap(),
    );
    assert_eq!((v.dims, v.timesteps, v.voxel_type()), ([64, 64, 36], 3, VoxelType::I16));
    assert_close(sum(&v), 127793289.0, 0.0, "sum");
    assert_close(v.spacing[2], 3.6, 1e-5, "slice spacing");
    assert_close(v.time_step_s.unwrap(), 2.2, 1e-6, "TR from pixdim[4]");
    // The oracle's flat (t·z, y, x) index 5 is timestep 0, slice 5.
    assert_eq!(v.value(10, 20, 5, 0), 128.0);
}

#[test]
fn metaimage_separate_file_and_zlib_compressed() {
    let d = need_data!();
    let v = open(d.join("vtk_headmrvolume/HeadMRVolume.mhd").to_str().unwrap());
    check(
        &v,
        [48, 62, 42],
        VoxelType::U8,
        [4.0; 3],
        3058332.0,
        &[([10, 20, 30], 32.0), ([24, 31, 21], 79.0), ([0, 0, 0], 1.0)],
    );
    let f = open(d.join("vtk_frogtissue/frogtissue.mhd").to_str().unwrap());
    check(
        &f,
        [500, 470, 136],
        VoxelType::U8,
        [1.0, 1.0, 1.5],
        12279472.0,
        &[([250, 235, 68], 6.0)],
    );
    assert_eq!(f.stats.max, 29.0, "label map 0…29");
}

#[test]
fn vtk_legacy_binary_with_aspect_ratio_and_trailing_byte() {
    let d = need_data!();
    let v = open(d.join("vtk_ironprot/ironProt.vtk").to_str().unwrap());
    check(
        &v,
        [68, 68, 68],
        VoxelType::U8,
        [1.0; 3],
        4131089.0,
        &[([31, 40, 25], 94.0), ([10, 20, 30], 0.0)],
    );
}

#[test]
fn vti_inline_base64_zlib_blocks() {
    let d = need_data!();
    let v = open(d.join("vtk_hydrogen/hydrogen.vti").to_str().unwrap());
    assert_eq!((v.dims, v.voxel_type()), ([64, 64, 64], VoxelType::F32));
    assert_close(sum(&v), 4856.008970333326, 1e-6, "sum");
    assert_close(v.value(10, 20, 30, 0), 0.015506000258028507, 1e-9, "voxel");
    assert_close(v.value(31, 40, 25, 0), 0.0028490000404417515, 1e-9, "voxel");
}

#[test]
fn slc_run_length_slices() {
    let d = need_data!();
    let v = open(d.join("vtk_neghip/neghip.slc").to_str().unwrap());
    check(
        &v,
        [66, 66, 66],
        VoxelType::U8,
        [1.0; 3],
        4824177.0,
        &[([10, 20, 30], 211.0), ([33, 33, 33], 0.0)],
    );
}

#[test]
fn vtkjs_folder_with_gzip_array() {
    let d = need_data!();
    let v = open(d.join("vtkjs_lidc2_ct/LIDC2.vti").to_str().unwrap());
    check(
        &v,
        [256, 256, 133],
        VoxelType::U8,
        [1.40625, 1.40625, 2.5],
        61489178.0,
        &[([128, 128, 66], 128.0), ([100, 150, 20], 255.0)],
    );
}

#[test]
fn headerless_raw_file() {
    let d = need_data!();
    let v = load(
        d.join("cuda_bucky/Bucky.raw").to_str().unwrap(),
        &raw(VoxelType::U8, &[32, 32, 32], Endian::Little, None),
    )
    .unwrap();
    check(
        &v,
        [32, 32, 32],
        VoxelType::U8,
        [1.0; 3],
        1174726.0,
        &[([10, 20, 30], 18.0), ([16, 16, 16], 1.0)],
    );
    // Without --raw the error says how to describe it.
    let e = load(
        d.join("cuda_bucky/Bucky.raw").to_str().unwrap(),
        &LoadOptions::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("Bucky.raw") && e.contains("--raw TYPE --dims"), "{e}");
}
