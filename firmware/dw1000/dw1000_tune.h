/* SPDX-License-Identifier: BSD-3-Clause */
/**
 * @file dw1000_tune.h
 * @brief Radio settings, the register values they require, and PHY frame timing.
 *
 * Pure functions (no I/O), shared by the driver (which writes these values) and the simulated
 * chip (which checks that the values it finds match the configuration it is asked to use, so a
 * driver that forgets a tuning register loses frames in simulation as it would on hardware).
 * Tables: DW1000 User Manual §2.5.5 ("Default configurations that should be modified") and the
 * sub-register descriptions of §7.2.40 (DRX_CONF), §7.2.41 (RF_CONF), §7.2.43 (TX_CAL),
 * §7.2.44 (FS_CTRL), §7.2.47 (LDE_IF), Table 20 (TX_POWER reference values).
 */
#ifndef DW1000_TUNE_H
#define DW1000_TUNE_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/** Radio settings of one device (both ends of a link must agree on all but tx_power). */
struct dw1000_radio {
	uint32_t tx_power;       /**< TX_POWER register value; 0 = the manual's reference value */
	uint16_t preamble_len;   /**< 64, 128, 256, 512, 1024, 1536, 2048 or 4096 symbols */
	uint16_t data_rate_kbps; /**< 110, 850 or 6800 */
	uint8_t channel;         /**< 1, 2, 3, 4, 5 or 7 */
	uint8_t prf_mhz;         /**< 16 or 64 */
	uint8_t preamble_code;   /**< valid for the channel and PRF (IEEE 802.15.4-2011 §14) */
	bool smart_power;        /**< smart TX power (6.8 Mb/s short frames boosted) */
};

/** Register values a radio configuration requires. */
struct dw1000_tuning {
	uint32_t chan_ctrl;
	uint32_t tx_fctrl;    /**< bits 31:10 (rate, PRF, preamble); frame length added per frame */
	uint32_t sys_cfg_set; /**< SYS_CFG bits this configuration sets (RXM110K, DIS_STXP) */
	uint16_t agc_tune1;
	uint32_t agc_tune2;
	uint16_t agc_tune3;
	uint16_t drx_tune0b;
	uint16_t drx_tune1a;
	uint16_t drx_tune1b;
	uint32_t drx_tune2;
	uint16_t drx_sfdtoc;
	uint16_t drx_tune4h;
	uint8_t rf_rxctrlh;
	uint32_t rf_txctrl;
	uint8_t tc_pgdelay;
	uint32_t fs_pllcfg;
	uint8_t fs_plltune;
	uint8_t lde_cfg1;
	uint16_t lde_cfg2;
	uint16_t lde_repc;
	uint32_t tx_power;
};

/** Default radio: channel 2, 64 MHz PRF, 128-symbol preamble, code 9, 6.8 Mb/s. */
void dw1000_radio_default(struct dw1000_radio *r);

/**
 * @brief Check a radio configuration.
 * @param[out] why static text naming the bad field (may be NULL)
 * @retval 0 valid
 * @retval -EINVAL a field or the combination is not supported by the DW1000
 */
__attribute__((warn_unused_result)) int dw1000_radio_check(const struct dw1000_radio *r,
							   const char **why);

/**
 * @brief Register values for @p r.
 * @retval 0 success
 * @retval -EINVAL @p r fails dw1000_radio_check()
 */
__attribute__((warn_unused_result)) int dw1000_tuning_for(const struct dw1000_radio *r,
							  struct dw1000_tuning *t);

/** @brief Preamble acquisition chunk size for a preamble length [symbols] (User Manual Table 6). */
uint16_t dw1000_pac_symbols(uint16_t preamble_len);

/** @brief SFD length [symbols] (standard SFD: 8, or 64 at 110 kb/s). */
uint16_t dw1000_sfd_symbols(uint16_t data_rate_kbps);

/** @brief Carrier centre frequency of a channel [Hz]. */
double dw1000_channel_hz(uint8_t channel);

/** PHY timing of one frame [ps]. RMARKER (the timestamped instant) = start + shr_ps. */
struct dw1000_frame_timing {
	int64_t shr_ps;   /**< preamble + SFD */
	int64_t phr_ps;   /**< PHY header */
	int64_t data_ps;  /**< payload incl. FCS, with Reed-Solomon parity */
	int64_t total_ps; /**< whole frame on air */
};

/**
 * @brief Airtime of a frame of @p len octets (including the 2-octet FCS).
 *
 * Preamble symbol 496 chips (16 MHz PRF) or 508 chips (64 MHz) at 499.2 MHz; PHR 21 symbols at
 * 850 kb/s (110 kb/s in 110k mode); data bits 8*len plus 48 Reed-Solomon parity bits per
 * 330-bit block, at 64 / 512 / 4096 chips per bit for 6.8M / 850k / 110k (User Manual §3,
 * IEEE 802.15.4-2011 §14).
 */
void dw1000_frame_timing(const struct dw1000_radio *r, size_t len, struct dw1000_frame_timing *t);

#ifdef __cplusplus
}
#endif
#endif /* DW1000_TUNE_H */
