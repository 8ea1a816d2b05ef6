//! The RLDS driver: TFDS dataset directories (`<root>/<name>/<version>/` with features.json,
//! dataset_info.json and TFRecord shards of one `tf.train.Example` per episode), as written by
//! TFDS and read by Octo and OpenVLA. No TensorFlow: the record framing, the Example messages
//! and the feature specs are implemented here from their definitions.

pub mod oxe;
