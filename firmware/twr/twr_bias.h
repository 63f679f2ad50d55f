/* SPDX-License-Identifier: BSD-3-Clause */
/**
 * @file twr_bias.h
 * @brief DW1000 range bias against received signal level (Decawave APS011).
 *
 * The DW1000's leading-edge detector reports a range that depends on the received level: short
 * by ~10-20 cm at strong signals (-61 dBm), long by ~5-10 cm at weak ones (-95 dBm), zero near
 * -77 dBm (64 MHz PRF) or -81 dBm (16 MHz PRF). APS011 ("Sources of error in DW1000 based
 * two-way ranging (TWR) schemes") tabulates the bias in 2 dB steps for the 500 MHz
 * channels (1, 2, 3, 5) and the 900 MHz channels (4, 7) at both PRFs. This is that table with
 * linear interpolation; the simulated chip applies the same curve, the firmware removes it.
 */
#ifndef TWR_BIAS_H
#define TWR_BIAS_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/** Received level of the table's first entry [dBm]; entries follow every -2 dB. */
#define TWR_BIAS_RSL_TOP_DBM  (-61.0f)
#define TWR_BIAS_RSL_STEP_DBM 2.0f
#define TWR_BIAS_ENTRIES      18

/**
 * @brief Range bias (measured - true) at received level @p rx_dbm [mm]; clamped to the table's
 *        end values outside -61 .. -95 dBm.
 */
float twr_bias_mm(uint8_t channel, uint8_t prf_mhz, float rx_dbm);

#ifdef __cplusplus
}
#endif
#endif /* TWR_BIAS_H */
