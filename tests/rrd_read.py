"""Reading otpviz's .rrd files back in tests: chunks by entity path, a component against a timeline."""

import numpy as np


def chunks_by_path(path):
    from rerun.chunk import RrdReader

    out = {}
    for c in RrdReader(str(path)).stream():
        out.setdefault(c.entity_path, []).append(c)
    return out


def column(chunks, name, index="frame"):
    """(the index, the values) of component ``name`` in time order; ``sensor_time`` in s."""
    import pyarrow as pa

    values, times = [], []
    for c in chunks:
        if c.is_static:
            continue
        b = c.to_record_batch()
        if name in b.schema.names:
            at = b.column(index)
            times += (np.asarray(at.cast(pa.int64())) * 1e-9).tolist() if pa.types.is_duration(at.type) else at.to_pylist()
            values += b.column(name).to_pylist()
    order = np.argsort(times)
    return np.array(times)[order], [values[k] for k in order]
