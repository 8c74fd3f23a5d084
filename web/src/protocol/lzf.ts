// LZF decompression (Marc Lehmann's liblzf format, as lzf_decompress reads it), bounds-checked: a
// control byte below 32 starts a literal run of ctrl + 1 bytes; otherwise it is a back reference of
// length (ctrl >> 5) + 2 (a length field of 7 continues in the next byte) at distance
// ((ctrl & 31) << 8 | next byte) + 1. Malformed input throws; nothing is read or written out of bounds.

export class LzfError extends Error {
  constructor(
    message: string,
    /** Bytes written before the problem. */
    readonly written: number,
  ) {
    super(message);
    this.name = "LzfError";
  }
}

/** Decompresses `input` into exactly `outputSize` bytes (throws LzfError when it does not fill them). */
export function lzfDecompress(input: Uint8Array, outputSize: number): Uint8Array {
  const out = new Uint8Array(outputSize);
  let ip = 0;
  let op = 0;
  while (ip < input.length) {
    const ctrl = input[ip++];
    if (ctrl < 32) {
      const n = ctrl + 1;
      if (op + n > outputSize) throw new LzfError(`literal run of ${n} at byte ${ip - 1} overflows the output`, op);
      if (ip + n > input.length) throw new LzfError(`literal run of ${n} at byte ${ip - 1} is truncated`, op);
      out.set(input.subarray(ip, ip + n), op);
      ip += n;
      op += n;
    } else {
      let len = ctrl >> 5;
      if (len === 7) {
        if (ip >= input.length) throw new LzfError(`back reference at byte ${ip - 1} is truncated`, op);
        len += input[ip++];
      }
      if (ip >= input.length) throw new LzfError(`back reference at byte ${ip - 1} is truncated`, op);
      const ref = op - ((ctrl & 0x1f) << 8) - input[ip++] - 1;
      len += 2;
      if (op + len > outputSize) throw new LzfError(`back reference of ${len} overflows the output`, op);
      if (ref < 0) throw new LzfError(`back reference before the start of the output at byte ${ip - 2}`, op);
      // Byte by byte: the source may overlap what this copy writes (runs).
      for (let k = 0; k < len; ++k) out[op + k] = out[ref + k];
      op += len;
    }
  }
  if (op !== outputSize) throw new LzfError(`decompressed ${op} bytes`, op);
  return out;
}
