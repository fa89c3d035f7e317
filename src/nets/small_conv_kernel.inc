// The small-convolution kernel, written once for any vector width (included by
// small_conv_cpu.cc inside one namespace and one `#pragma GCC target` region per
// instruction set). Before the include, the region defines `struct Isa` with
//   V, M                        a float vector and a lane mask
//   kLanes                      floats per vector
//   kVecs<kO>, kRows<kO>        vectors per output row and channel, rows per pass
//   Set1, Load, MaskLoad, Store, MaskStore, Fma, Relu, Mask(p, w)
// The accumulators, kO x kRows x kVecs vectors, must stay in registers.

// kVecs * kLanes pixels from column x0 of kR output rows from y0, for kO output channels
// and a kK x kK kernel. The loops unroll completely, so each loaded input vector feeds the
// kO channels of every output row its input row reaches without a branch. kEdge: the pass
// reads past the image's edges (zero padding: rows skipped, columns by masked loads, which
// do not fault on the lanes they skip) or writes past its last column or row.
template <int kO, int kR, int kK, bool kEdge>
inline void Pass(const Layer& l, int64_t y0, int64_t x0) {
  constexpr int kV = Isa::template kVecs<kO>;
  constexpr int kL = Isa::kLanes;
  constexpr int kPad = kK / 2;
  using V = typename Isa::V;
  using M = typename Isa::M;
  V acc[kO][kR][kV];
#pragma GCC unroll 8
  for (int o = 0; o < kO; ++o) {
    const V b = Isa::Set1(l.bias[o]);
#pragma GCC unroll 8
    for (int r = 0; r < kR; ++r)
#pragma GCC unroll 3
      for (int j = 0; j < kV; ++j) acc[o][r][j] = b;
  }
  M masks[kV][kK];
  if constexpr (kEdge) {
    for (int j = 0; j < kV; ++j)
      for (int kx = 0; kx < kK; ++kx) masks[j][kx] = Isa::Mask(x0 + kL * j + kx - kPad, l.w);
  }
  for (int64_t ci = 0; ci < l.c; ++ci) {
    const float* wc = l.packed + ci * kK * kK * kO;
    if constexpr (kO == 1) {
      // One output channel: a kernel row's kK weights stay in registers and each input
      // vector is an FMA's memory operand (loads and FMAs then both run at two a cycle);
      // sharing loads across rows as below made GCC spill the accumulators.
#pragma GCC unroll 7
      for (int ky = 0; ky < kK; ++ky) {
        V wv[kK];
#pragma GCC unroll 7
        for (int kx = 0; kx < kK; ++kx) wv[kx] = Isa::Set1(wc[ky * kK + kx]);
#pragma GCC unroll 8
        for (int r = 0; r < kR; ++r) {
          const int64_t yy = y0 + r + ky - kPad;
          if (kEdge && (yy < 0 || yy >= l.h)) continue;
          const float* row = l.x.Row(ci, yy, l.w) + x0 - kPad;
#pragma GCC unroll 7
          for (int kx = 0; kx < kK; ++kx)
#pragma GCC unroll 3
            for (int j = 0; j < kV; ++j) {
              const V v = kEdge ? Isa::MaskLoad(masks[j][kx], row + kx + kL * j)
                                : Isa::Load(row + kx + kL * j);
              acc[0][r][j] = Isa::Fma(wv[kx], v, acc[0][r][j]);
            }
        }
      }
      continue;
    }
#pragma GCC unroll 12
    for (int i = 0; i < kR + kK - 1; ++i) {  // input rows y0 - pad .. y0 + kR - 1 + pad
      const int64_t yy = y0 + i - kPad;
      if (kEdge && (yy < 0 || yy >= l.h)) continue;  // zero padding above and below
      // Column x0 - pad of the input row; the masked loads never touch lanes before 0.
      const float* row = l.x.Row(ci, yy, l.w) + x0 - kPad;
#pragma GCC unroll 7
      for (int kx = 0; kx < kK; ++kx) {
        V v[kV];
#pragma GCC unroll 3
        for (int j = 0; j < kV; ++j) {
          if constexpr (kEdge) {
            v[j] = Isa::MaskLoad(masks[j][kx], row + kx + kL * j);
          } else {
            v[j] = Isa::Load(row + kx + kL * j);
          }
        }
#pragma GCC unroll 8
        for (int r = 0; r < kR; ++r) {
          const int ky = i - r;  // this input row's tap for output row y0 + r
          if (ky < 0 || ky >= kK) continue;  // decided at compile time
          const float* wk = wc + (ky * kK + kx) * kO;
#pragma GCC unroll 8
          for (int o = 0; o < kO; ++o) {
            const V wv = Isa::Set1(wk[o]);
#pragma GCC unroll 3
            for (int j = 0; j < kV; ++j) acc[o][r][j] = Isa::Fma(wv, v[j], acc[o][r][j]);
          }
        }
      }
    }
  }
  // Every loop over the accumulators unrolls: one indexed at run time would keep them
  // all in memory.
#pragma GCC unroll 8
  for (int r = 0; r < kR; ++r) {
    if (kEdge && y0 + r >= l.h) continue;
#pragma GCC unroll 8
    for (int o = 0; o < kO; ++o) {
      float* dst = l.out.Row(o, y0 + r, l.w) + x0;
#pragma GCC unroll 3
      for (int j = 0; j < kV; ++j) {
        const V v = l.relu ? Isa::Relu(acc[o][r][j]) : acc[o][r][j];
        if constexpr (kEdge) {
          Isa::MaskStore(dst + kL * j, Isa::Mask(x0 + kL * j, l.w), v);
        } else {
          Isa::Store(dst + kL * j, v);
        }
      }
    }
  }
}

// Output rows y0 .. y0 + kRows<kO> - 1 (those below H are skipped).
template <int kO, int kK>
void Rows(const Layer& l, int64_t y0) {
  constexpr int kR = Isa::template kRows<kO>;
  constexpr int kChunk = Isa::template kVecs<kO> * Isa::kLanes;
  static_assert(kO * kR * Isa::template kVecs<kO> <= Isa::kMaxAccumulators,
                "accumulators must stay in registers");
  constexpr int kPad = kK / 2;
  const bool rows_inside = y0 - kPad >= 0 && y0 + kR + kPad <= l.h;
  for (int64_t x0 = 0; x0 < l.w; x0 += kChunk) {
    if (rows_inside && x0 - kPad >= 0 && x0 + kChunk + kPad <= l.w) {
      Pass<kO, kR, kK, false>(l, y0, x0);
    } else {
      Pass<kO, kR, kK, true>(l, y0, x0);
    }
  }
}

template <int kO>
void RowsOfKernel(const Layer& l, int k, int64_t y0) {
  switch (k) {
    case 1: return Rows<kO, 1>(l, y0);
    case 3: return Rows<kO, 3>(l, y0);
    case 5: return Rows<kO, 5>(l, y0);
    default: return Rows<kO, 7>(l, y0);
  }
}
static_assert(kSmallConvMaxKernel == 7, "RowsOfKernel instantiates the odd sizes up to 7");

// The entry points small_conv_cpu.cc dispatches to: a chain layer's pass over
// kSmallConvOutBlock channels, one row; the head's single channel, kRows<1> rows.
void ChainRows(const Layer& l, int k, int64_t y0) { RowsOfKernel<kSmallConvOutBlock>(l, k, y0); }
void HeadRows(const Layer& l, int k, int64_t y0) { RowsOfKernel<1>(l, k, y0); }
constexpr int kHeadRows = Isa::template kRows<1>;
