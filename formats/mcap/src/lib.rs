//! The MCAP driver: ROS 2 recordings (and any MCAP) read through the `mcap` crate over a
//! memory map, ROS 2 CDR messages decoded from the schema text in the file.

pub mod cdr;
pub mod records;
pub mod ros2msg;
