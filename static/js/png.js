// Minimal PNG decoder for exact pixel values (16-bit sensor depth, 8-bit instance ids),
// which a <canvas> cannot give (it converts everything to 8-bit RGBA and may colour-manage).
// Supports non-interlaced PNGs of colour types 0 (grey), 2 (RGB), 4 (grey+alpha),
// 6 (RGBA) at bit depth 8 or 16 — what the server (OpenCV) writes. zlib via the
// browser's DecompressionStream; no library.

const SIGNATURE = [137, 80, 78, 71, 13, 10, 26, 10];
const CHANNELS = { 0: 1, 2: 3, 4: 2, 6: 4 };

export class PngError extends Error {}

async function inflate(bytes) {
  const stream = new Blob([bytes]).stream().pipeThrough(new DecompressionStream("deflate"));
  return new Uint8Array(await new Response(stream).arrayBuffer());
}

function paeth(a, b, c) {
  const p = a + b - c;
  const pa = Math.abs(p - a), pb = Math.abs(p - b), pc = Math.abs(p - c);
  if (pa <= pb && pa <= pc) return a;
  return pb <= pc ? b : c;
}

/**
 * Decode PNG bytes.
 * @param {ArrayBuffer|Uint8Array} buffer
 * @returns {Promise<{width:number,height:number,channels:number,bitDepth:number,
 *   data:Uint8Array|Uint16Array}>} data: row-major, `channels` values per pixel.
 */
export async function decodePng(buffer) {
  const bytes = buffer instanceof Uint8Array ? buffer : new Uint8Array(buffer);
  for (let i = 0; i < 8; i++) {
    if (bytes[i] !== SIGNATURE[i]) throw new PngError("not a PNG file");
  }
  const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
  let pos = 8;
  let width = 0, height = 0, bitDepth = 0, colorType = 0, interlace = 0;
  const idat = [];
  let idatLength = 0;
  while (pos + 8 <= bytes.length) {
    const length = view.getUint32(pos);
    const type = String.fromCharCode(bytes[pos + 4], bytes[pos + 5], bytes[pos + 6], bytes[pos + 7]);
    const body = bytes.subarray(pos + 8, pos + 8 + length);
    if (type === "IHDR") {
      width = view.getUint32(pos + 8);
      height = view.getUint32(pos + 12);
      bitDepth = bytes[pos + 16];
      colorType = bytes[pos + 17];
      interlace = bytes[pos + 20];
    } else if (type === "IDAT") {
      idat.push(body);
      idatLength += body.length;
    } else if (type === "IEND") {
      break;
    }
    pos += 12 + length;
  }
  const channels = CHANNELS[colorType];
  if (!width || !height) throw new PngError("PNG without IHDR");
  if (!channels || (bitDepth !== 8 && bitDepth !== 16)) {
    throw new PngError(`unsupported PNG (colour type ${colorType}, ${bitDepth}-bit)`);
  }
  if (interlace) throw new PngError("interlaced PNG not supported");
  const joined = new Uint8Array(idatLength);
  let off = 0;
  for (const part of idat) { joined.set(part, off); off += part.length; }
  const raw = await inflate(joined);

  const bpp = channels * (bitDepth / 8); // bytes per pixel
  const stride = width * bpp;
  if (raw.length < height * (stride + 1)) throw new PngError("truncated PNG data");
  const out = new Uint8Array(height * stride);
  let prev = new Uint8Array(stride);
  for (let y = 0; y < height; y++) {
    const filter = raw[y * (stride + 1)];
    const src = raw.subarray(y * (stride + 1) + 1, (y + 1) * (stride + 1));
    const row = out.subarray(y * stride, (y + 1) * stride);
    for (let x = 0; x < stride; x++) {
      const a = x >= bpp ? row[x - bpp] : 0;
      const b = prev[x];
      const c = x >= bpp ? prev[x - bpp] : 0;
      let v = src[x];
      switch (filter) {
        case 0: break;
        case 1: v += a; break;
        case 2: v += b; break;
        case 3: v += (a + b) >> 1; break;
        case 4: v += paeth(a, b, c); break;
        default: throw new PngError(`bad PNG filter ${filter} in row ${y}`);
      }
      row[x] = v & 255;
    }
    prev = row;
  }
  if (bitDepth === 8) return { width, height, channels, bitDepth, data: out };
  const data16 = new Uint16Array(width * height * channels);
  for (let i = 0; i < data16.length; i++) data16[i] = (out[2 * i] << 8) | out[2 * i + 1];
  return { width, height, channels, bitDepth, data: data16 };
}
