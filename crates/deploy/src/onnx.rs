//! A minimal ONNX writer: the few protobuf messages a feed-forward policy graph needs, encoded by
//! hand (no ONNX or protobuf crate is needed to write).
//!
//! Field numbers and wire types are those of `onnx/onnx.proto` (proto2, IR version 7+):
//! ModelProto {ir_version = 1, producer_name = 2, producer_version = 3, domain = 4,
//! model_version = 5, doc_string = 6, graph = 7, opset_import = 8, metadata_props = 14};
//! OperatorSetIdProto {domain = 1, version = 2}; StringStringEntryProto {key = 1, value = 2};
//! GraphProto {node = 1, name = 2, initializer = 5, doc_string = 10, input = 11, output = 12};
//! NodeProto {input = 1, output = 2, name = 3, op_type = 4, attribute = 5, doc_string = 6, domain = 7};
//! AttributeProto {name = 1, i = 3, type = 20 (INT = 2)};
//! TensorProto {dims = 1 (int64), data_type = 2 (FLOAT = 1, INT64 = 7), name = 8, raw_data = 9
//! (little-endian)};
//! ValueInfoProto {name = 1, type = 2, doc_string = 3}; TypeProto {tensor_type = 1};
//! TypeProto.Tensor {elem_type = 1, shape = 2}; TensorShapeProto {dim = 1};
//! Dimension {dim_value = 1, dim_param = 2}.
//! Protobuf wire format: a field is `key = (number << 3) | wire_type` as a varint, then a varint
//! (wire type 0: integers, enums) or a varint length and the bytes (wire type 2: strings, bytes,
//! sub-messages, packed repeated scalars). Repeated `dims` are written unpacked (one key each),
//! which every proto2/proto3 reader accepts.
//!
//! The output is checked by reading it back with tract-onnx and onnxruntime (tests/cli_export.rs,
//! scripts/check_onnx.py).

/// ONNX `TensorProto.DataType.FLOAT`.
pub const FLOAT: i64 = 1;
/// ONNX `TensorProto.DataType.INT64`.
pub const INT64: i64 = 7;
/// ONNX `AttributeProto.AttributeType.INT`.
const ATTRIBUTE_INT: i64 = 2;

/// Appends protobuf fields to a byte buffer.
#[derive(Debug, Default, Clone)]
struct Pb(Vec<u8>);

impl Pb {
    fn varint(&mut self, mut v: u64) {
        while v >= 0x80 {
            self.0.push((v as u8) | 0x80);
            v >>= 7;
        }
        self.0.push(v as u8);
    }
    fn key(&mut self, field: u32, wire: u8) {
        self.varint(((field as u64) << 3) | wire as u64);
    }
    /// An int64/int32/enum field (negative values as 10-byte two's complement, as protobuf does).
    fn int(&mut self, field: u32, v: i64) {
        self.key(field, 0);
        self.varint(v as u64);
    }
    fn bytes(&mut self, field: u32, b: &[u8]) {
        self.key(field, 2);
        self.varint(b.len() as u64);
        self.0.extend_from_slice(b);
    }
    fn string(&mut self, field: u32, s: &str) {
        self.bytes(field, s.as_bytes());
    }
    fn message(&mut self, field: u32, m: &Pb) {
        self.bytes(field, &m.0);
    }
}

/// A dimension of a value's shape.
#[derive(Debug, Clone, PartialEq)]
pub enum Dim {
    /// A fixed size.
    Fixed(i64),
    /// A named, runtime-chosen size (e.g. the batch).
    Symbolic(String),
}

/// A graph input or output: a float tensor with a shape.
#[derive(Debug, Clone, PartialEq)]
pub struct ValueInfo {
    /// The value's name in the graph.
    pub name: String,
    /// Its shape.
    pub dims: Vec<Dim>,
    /// Its doc string (layout and units).
    pub doc: String,
}

/// Values of a constant tensor, row-major.
#[derive(Debug, Clone, PartialEq)]
pub enum TensorData {
    /// float32 values (weights, coefficients).
    Float(Vec<f32>),
    /// int64 values (indices).
    Int64(Vec<i64>),
}

/// A constant tensor (an initializer).
#[derive(Debug, Clone, PartialEq)]
pub struct Tensor {
    /// The tensor's name in the graph.
    pub name: String,
    /// Its shape.
    pub dims: Vec<i64>,
    /// Its values.
    pub data: TensorData,
}

/// One operator application, with its integer attributes (the policy graph needs no others:
/// `Gather`'s `axis`).
#[derive(Debug, Clone, PartialEq)]
pub struct Node {
    /// ONNX operator (e.g. `MatMul`, `Relu`).
    pub op_type: String,
    /// The node's unique name.
    pub name: String,
    /// Names of its input values, in operator order.
    pub inputs: Vec<String>,
    /// Names of its output values.
    pub outputs: Vec<String>,
    /// Integer attributes (name, value).
    pub int_attributes: Vec<(String, i64)>,
}

/// The model: one graph, the default-domain opset, free-form metadata.
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    /// ONNX IR version.
    pub ir_version: i64,
    /// Version of the default-domain operator set.
    pub opset: i64,
    /// Name of the program that wrote the model.
    pub producer_name: String,
    /// Its version.
    pub producer_version: String,
    /// The model's doc string.
    pub doc: String,
    /// Name of the graph.
    pub graph_name: String,
    /// Operators, in topological order.
    pub nodes: Vec<Node>,
    /// Constant tensors (weights, biases, coefficients).
    pub initializers: Vec<Tensor>,
    /// Graph inputs.
    pub inputs: Vec<ValueInfo>,
    /// Graph outputs.
    pub outputs: Vec<ValueInfo>,
    /// `metadata_props` entries (key, value).
    pub metadata: Vec<(String, String)>,
}

impl Tensor {
    fn encode(&self) -> Pb {
        let mut t = Pb::default();
        for &d in &self.dims {
            t.int(1, d);
        }
        let (data_type, raw): (i64, Vec<u8>) = match &self.data {
            TensorData::Float(v) => (FLOAT, v.iter().flat_map(|x| x.to_le_bytes()).collect()),
            TensorData::Int64(v) => (INT64, v.iter().flat_map(|x| x.to_le_bytes()).collect()),
        };
        t.int(2, data_type);
        t.string(8, &self.name);
        t.bytes(9, &raw);
        t
    }
}

impl ValueInfo {
    fn encode(&self) -> Pb {
        let mut shape = Pb::default();
        for d in &self.dims {
            let mut dim = Pb::default();
            match d {
                Dim::Fixed(n) => dim.int(1, *n),
                Dim::Symbolic(s) => dim.string(2, s),
            }
            shape.message(1, &dim);
        }
        let mut tensor_type = Pb::default();
        tensor_type.int(1, FLOAT);
        tensor_type.message(2, &shape);
        let mut ty = Pb::default();
        ty.message(1, &tensor_type);
        let mut v = Pb::default();
        v.string(1, &self.name);
        v.message(2, &ty);
        if !self.doc.is_empty() {
            v.string(3, &self.doc);
        }
        v
    }
}

impl Node {
    fn encode(&self) -> Pb {
        let mut n = Pb::default();
        for i in &self.inputs {
            n.string(1, i);
        }
        for o in &self.outputs {
            n.string(2, o);
        }
        n.string(3, &self.name);
        n.string(4, &self.op_type);
        for (name, value) in &self.int_attributes {
            let mut a = Pb::default();
            a.string(1, name);
            a.int(3, *value);
            a.int(20, ATTRIBUTE_INT);
            n.message(5, &a);
        }
        n
    }
}

impl Model {
    /// The serialised `ModelProto`.
    pub fn encode(&self) -> Vec<u8> {
        let mut g = Pb::default();
        for n in &self.nodes {
            g.message(1, &n.encode());
        }
        g.string(2, &self.graph_name);
        for t in &self.initializers {
            g.message(5, &t.encode());
        }
        for v in &self.inputs {
            g.message(11, &v.encode());
        }
        for v in &self.outputs {
            g.message(12, &v.encode());
        }
        let mut m = Pb::default();
        m.int(1, self.ir_version);
        m.string(2, &self.producer_name);
        m.string(3, &self.producer_version);
        if !self.doc.is_empty() {
            m.string(6, &self.doc);
        }
        m.message(7, &g);
        let mut opset = Pb::default();
        opset.string(1, "");
        opset.int(2, self.opset);
        m.message(8, &opset);
        for (k, v) in &self.metadata {
            let mut e = Pb::default();
            e.string(1, k);
            e.string(2, v);
            m.message(14, &e);
        }
        m.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn varints_and_keys_follow_the_wire_format() {
        // Examples of the protobuf encoding guide: 1 → 01, 150 → 96 01, field 1 varint key → 08.
        let mut p = Pb::default();
        p.varint(1);
        p.varint(150);
        p.int(1, 150);
        assert_eq!(p.0, [0x01, 0x96, 0x01, 0x08, 0x96, 0x01]);
        // A string field 2 "testing" → 12 07 74 65 73 74 69 6e 67.
        let mut s = Pb::default();
        s.string(2, "testing");
        assert_eq!(s.0, [0x12, 0x07, b't', b'e', b's', b't', b'i', b'n', b'g']);
        // Negative int64 takes ten bytes.
        let mut n = Pb::default();
        n.int(1, -1);
        assert_eq!(n.0.len(), 11);
        assert_eq!(n.0[10], 0x01);
    }

    #[test]
    fn a_tensor_is_dims_type_name_and_raw_data() {
        let t = Tensor { name: "w".into(), dims: vec![2, 1], data: TensorData::Float(vec![1.0, -2.0]) };
        let mut want = vec![0x08, 2, 0x08, 1, 0x10, 1, 0x42, 1, b'w', 0x4a, 8];
        want.extend_from_slice(&1.0f32.to_le_bytes());
        want.extend_from_slice(&(-2.0f32).to_le_bytes());
        assert_eq!(t.encode().0, want);
        // int64: data type 7, eight bytes a value.
        let t = Tensor { name: "i".into(), dims: vec![1], data: TensorData::Int64(vec![18]) };
        let mut want = vec![0x08, 1, 0x10, 7, 0x42, 1, b'i', 0x4a, 8];
        want.extend_from_slice(&18i64.to_le_bytes());
        assert_eq!(t.encode().0, want);
    }

    #[test]
    fn an_int_attribute_is_name_value_and_type() {
        let n = Node {
            op_type: "Gather".into(),
            name: "g".into(),
            inputs: vec!["x".into()],
            outputs: vec!["y".into()],
            int_attributes: vec![("axis".into(), 1)],
        };
        let bytes = n.encode().0;
        // attribute (field 5, length 11): name "axis" (0a 04 ...), i = 1 (18 01), type INT (a0 01 02).
        let want_attr = [0x2a, 11, 0x0a, 4, b'a', b'x', b'i', b's', 0x18, 1, 0xa0, 0x01, 2];
        assert!(bytes.ends_with(&want_attr), "{bytes:?}");
    }
}
