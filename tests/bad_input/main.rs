//! DESIGN §7 bad-input cases, one module per case, in one test binary (one link
//! instead of fifteen). Each asserts exit 1, one stderr line naming the file,
//! and that nothing is written.

#[path = "../common/mod.rs"]
mod common;

mod batch_folder;
mod corrupt_jpeg;
mod corrupt_png;
mod empty_mask;
mod full_mask;
mod huge_header;
mod mask_size;
mod missing_file;
mod nan_exr;
mod no_alpha_no_mask;
mod overwrite_input;
mod truncated_jpeg;
mod truncated_png;
mod unwritable_output;
mod zero_sized;
