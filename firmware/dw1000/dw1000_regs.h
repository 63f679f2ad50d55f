/* SPDX-License-Identifier: BSD-3-Clause */
/**
 * @file dw1000_regs.h
 * @brief The one DW1000 register table, shared by the driver and the simulated chip.
 *
 * Every (sub-)register the firmware touches is one row: register file id, sub-address, length
 * in octets, access flags and the reset value the DW1000 User Manual (v2.x, chapter 7) gives.
 * The driver addresses registers only through this table (so a wrong length or a write to a
 * read-only register is an assert, not a silent bug), and the register-level model in
 * hw/sim/ enforces the same access rules (writes to RO bytes ignored and counted, W1C bits
 * cleared by writing 1, volatile registers computed on read).
 *
 * Bit names follow the User Manual's field names with a DW1000_ prefix.
 */
#ifndef DW1000_REGS_H
#define DW1000_REGS_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/** Access flags of a register row (Linux regmap's readable / writeable / volatile / W1C). */
enum dw1000_access {
	DW1000_ACC_R = 1u << 0,        /**< readable */
	DW1000_ACC_W = 1u << 1,        /**< writable */
	DW1000_ACC_W1C = 1u << 2,      /**< writing 1 clears the bit (SYS_STATUS event bits) */
	DW1000_ACC_VOLATILE = 1u << 3, /**< changes without a host write: never cache it */
};

#define DW1000_RO  (DW1000_ACC_R)
#define DW1000_RW  (DW1000_ACC_R | DW1000_ACC_W)
#define DW1000_WO  (DW1000_ACC_W)
#define DW1000_ROV (DW1000_ACC_R | DW1000_ACC_VOLATILE)
#define DW1000_RWV (DW1000_ACC_R | DW1000_ACC_W | DW1000_ACC_VOLATILE)
#define DW1000_W1C (DW1000_ACC_R | DW1000_ACC_W1C | DW1000_ACC_VOLATILE)

/** Register rows, in register-map order. The row index is the register's handle. */
enum dw1000_reg {
	DW1000_DEV_ID,       /**< 0x00 device id, 0xDECA0130 */
	DW1000_EUI,          /**< 0x01 extended unique identifier */
	DW1000_PANADR,       /**< 0x03 PAN id [31:16], short address [15:0] */
	DW1000_SYS_CFG,      /**< 0x04 system configuration */
	DW1000_SYS_TIME,     /**< 0x06 system time counter, 40 bits, 512-tick steps */
	DW1000_TX_FCTRL,     /**< 0x08 transmit frame control */
	DW1000_TX_BUFFER,    /**< 0x09 transmit data buffer */
	DW1000_DX_TIME,      /**< 0x0A delayed send/receive time */
	DW1000_RX_FWTO,      /**< 0x0C receive frame wait timeout [~1.026 us units] */
	DW1000_SYS_CTRL,     /**< 0x0D system control (self-clearing command bits) */
	DW1000_SYS_MASK,     /**< 0x0E system event mask: which SYS_STATUS bits drive IRQ */
	DW1000_SYS_STATUS,   /**< 0x0F system event status, write 1 to clear */
	DW1000_RX_FINFO,     /**< 0x10 RX frame information */
	DW1000_RX_BUFFER,    /**< 0x11 receive data buffer */
	DW1000_RX_FQUAL,     /**< 0x12 RX frame quality (noise, FP_AMPL2/3, CIR_PWR) */
	DW1000_RX_TTCKI,     /**< 0x13 receiver time tracking interval */
	DW1000_RX_TTCKO,     /**< 0x14 receiver time tracking offset */
	DW1000_RX_TIME,      /**< 0x15 RX timestamp (adjusted), FP index, FP_AMPL1, raw */
	DW1000_TX_TIME,      /**< 0x17 TX timestamp (adjusted), raw */
	DW1000_TX_ANTD,      /**< 0x18 TX antenna delay [ticks] */
	DW1000_SYS_STATE,    /**< 0x19 system state (reserved in the manual) */
	DW1000_ACK_RESP_T,   /**< 0x1A wait-for-response turnaround [~1 us] */
	DW1000_RX_SNIFF,     /**< 0x1D sniff mode */
	DW1000_TX_POWER,     /**< 0x1E TX power control */
	DW1000_CHAN_CTRL,    /**< 0x1F channel control */
	DW1000_AGC_CTRL1,    /**< 0x23:02 */
	DW1000_AGC_TUNE1,    /**< 0x23:04 */
	DW1000_AGC_TUNE2,    /**< 0x23:0C */
	DW1000_AGC_TUNE3,    /**< 0x23:12 */
	DW1000_DRX_TUNE0B,   /**< 0x27:02 SFD detection threshold per data rate */
	DW1000_DRX_TUNE1A,   /**< 0x27:04 per PRF */
	DW1000_DRX_TUNE1B,   /**< 0x27:06 per preamble length / data rate */
	DW1000_DRX_TUNE2,    /**< 0x27:08 per PRF and PAC size */
	DW1000_DRX_SFDTOC,   /**< 0x27:20 SFD detection timeout [symbols] */
	DW1000_DRX_PRETOC,   /**< 0x27:24 preamble detection timeout [PAC] */
	DW1000_DRX_TUNE4H,   /**< 0x27:26 per preamble length */
	DW1000_DRX_CAR_INT,  /**< 0x27:28 carrier recovery integrator, 21-bit signed */
	DW1000_RXPACC_NOSAT, /**< 0x27:2C unsaturated preamble accumulation count */
	DW1000_RF_CONF,      /**< 0x28:00 */
	DW1000_RF_RXCTRLH,   /**< 0x28:0B per channel bandwidth */
	DW1000_RF_TXCTRL,    /**< 0x28:0C per channel */
	DW1000_RF_STATUS,    /**< 0x28:2C PLL lock status */
	DW1000_LDOTUNE,      /**< 0x28:30 LDO tuning (from OTP) */
	DW1000_TC_PGDELAY,   /**< 0x2A:0B pulse generator delay, per channel */
	DW1000_FS_PLLCFG,    /**< 0x2B:07 per channel */
	DW1000_FS_PLLTUNE,   /**< 0x2B:0B per channel */
	DW1000_FS_XTALT,     /**< 0x2B:0E crystal trim [4:0], bits [7:5] must be 011 */
	DW1000_OTP_WDAT,     /**< 0x2D:00 */
	DW1000_OTP_ADDR,     /**< 0x2D:04 */
	DW1000_OTP_CTRL,     /**< 0x2D:06 OTP read / LDE load commands */
	DW1000_OTP_STAT,     /**< 0x2D:08 */
	DW1000_OTP_RDAT,     /**< 0x2D:0A data of the last OTP read */
	DW1000_OTP_SRDAT,    /**< 0x2D:0E */
	DW1000_OTP_SF,       /**< 0x2D:12 special functions: LDO_KICK, OPS_KICK */
	DW1000_LDE_THRESH,   /**< 0x2E:0000 */
	DW1000_LDE_CFG1,     /**< 0x2E:0806 NTM / PMULT */
	DW1000_LDE_PPINDX,   /**< 0x2E:1000 */
	DW1000_LDE_PPAMPL,   /**< 0x2E:1002 */
	DW1000_LDE_RXANTD,   /**< 0x2E:1804 RX antenna delay [ticks] */
	DW1000_LDE_CFG2,     /**< 0x2E:1806 per PRF */
	DW1000_LDE_REPC,     /**< 0x2E:2804 replica avoidance, per preamble code */
	DW1000_PMSC_CTRL0,   /**< 0x36:00 clocks, soft reset */
	DW1000_PMSC_CTRL1,   /**< 0x36:04 */
	DW1000_PMSC_LEDC,    /**< 0x36:28 */
	DW1000_REG_COUNT
};

/** One row of the table. */
struct dw1000_reg_desc {
	uint8_t file;   /**< register file id, 0x00..0x3F */
	uint16_t sub;   /**< sub-address, 0..0x7FFF */
	uint16_t len;   /**< length [octets] */
	uint8_t access; /**< OR of enum dw1000_access */
	uint64_t reset; /**< reset value (registers up to 8 octets; 0 for buffers) */
	const char *name;
};

/** The table, indexed by enum dw1000_reg. */
extern const struct dw1000_reg_desc dw1000_regs[DW1000_REG_COUNT];

/** @brief Row of register @p r (asserts @p r is valid). */
const struct dw1000_reg_desc *dw1000_reg(enum dw1000_reg r);

/**
 * @brief Find the row containing bytes [@p sub, @p sub + @p len) of register file @p file.
 * @return the row index, or -1 when the range is not inside one documented row
 */
int dw1000_reg_find(uint8_t file, uint16_t sub, uint16_t len);

/* --- device constants ------------------------------------------------------------------------ */

#define DW1000_DEVICE_ID 0xDECA0130u

/** SPI clock limit before the PLL locks (system clock on the 19.2 MHz XTI) [Hz]. */
#define DW1000_SPI_SLOW_MAX_HZ 3000000u
/** SPI clock limit with the PLL locked [Hz]. */
#define DW1000_SPI_FAST_MAX_HZ 20000000u

/* SPI transaction header (User Manual §2.2.1.2): byte 0 bit 7 = write, bit 6 = sub-index
 * follows, bits 5:0 = file id; sub-index byte bit 7 = extended (a third byte follows with
 * sub-address bits 14:7), bits 6:0 = sub-address bits 6:0. */
#define DW1000_SPI_WRITE   0x80u
#define DW1000_SPI_SUB     0x40u
#define DW1000_SPI_EXT     0x80u
#define DW1000_SPI_HDR_MAX 3u

/* SYS_CFG (0x04) */
#define DW1000_SYS_CFG_FFEN     (1u << 0)
#define DW1000_SYS_CFG_HIRQ_POL (1u << 9)
#define DW1000_SYS_CFG_DIS_DRXB (1u << 12)
#define DW1000_SYS_CFG_DIS_STXP (1u << 18)
#define DW1000_SYS_CFG_RXM110K  (1u << 22)
#define DW1000_SYS_CFG_RXWTOE   (1u << 28)
#define DW1000_SYS_CFG_RXAUTR   (1u << 29)

/* TX_FCTRL (0x08) */
#define DW1000_TX_FCTRL_TFLEN_MASK  0x7Fu
#define DW1000_TX_FCTRL_TXBR_SHIFT  13
#define DW1000_TX_FCTRL_TR          (1u << 15)
#define DW1000_TX_FCTRL_TXPRF_SHIFT 16
#define DW1000_TX_FCTRL_TXPSR_SHIFT 18 /* TXPSR [19:18] and PE [21:20] together: 4 bits */

/* SYS_CTRL (0x0D) */
#define DW1000_SYS_CTRL_SFCST     (1u << 0)
#define DW1000_SYS_CTRL_TXSTRT    (1u << 1)
#define DW1000_SYS_CTRL_TXDLYS    (1u << 2)
#define DW1000_SYS_CTRL_TRXOFF    (1u << 6)
#define DW1000_SYS_CTRL_WAIT4RESP (1u << 7)
#define DW1000_SYS_CTRL_RXENAB    (1u << 8)
#define DW1000_SYS_CTRL_RXDLYE    (1u << 9)

/* SYS_STATUS (0x0F), 40 bits */
#define DW1000_SYS_STATUS_IRQS      (1ull << 0)
#define DW1000_SYS_STATUS_CPLOCK    (1ull << 1)
#define DW1000_SYS_STATUS_TXFRB     (1ull << 4)
#define DW1000_SYS_STATUS_TXPRS     (1ull << 5)
#define DW1000_SYS_STATUS_TXPHS     (1ull << 6)
#define DW1000_SYS_STATUS_TXFRS     (1ull << 7)
#define DW1000_SYS_STATUS_RXPRD     (1ull << 8)
#define DW1000_SYS_STATUS_RXSFDD    (1ull << 9)
#define DW1000_SYS_STATUS_LDEDONE   (1ull << 10)
#define DW1000_SYS_STATUS_RXPHD     (1ull << 11)
#define DW1000_SYS_STATUS_RXPHE     (1ull << 12)
#define DW1000_SYS_STATUS_RXDFR     (1ull << 13)
#define DW1000_SYS_STATUS_RXFCG     (1ull << 14)
#define DW1000_SYS_STATUS_RXFCE     (1ull << 15)
#define DW1000_SYS_STATUS_RXRFSL    (1ull << 16)
#define DW1000_SYS_STATUS_RXRFTO    (1ull << 17)
#define DW1000_SYS_STATUS_LDEERR    (1ull << 18)
#define DW1000_SYS_STATUS_RXOVRR    (1ull << 20)
#define DW1000_SYS_STATUS_RXPTO     (1ull << 21)
#define DW1000_SYS_STATUS_SLP2INIT  (1ull << 23)
#define DW1000_SYS_STATUS_RFPLL_LL  (1ull << 24)
#define DW1000_SYS_STATUS_CLKPLL_LL (1ull << 25)
#define DW1000_SYS_STATUS_RXSFDTO   (1ull << 26)
#define DW1000_SYS_STATUS_HPDWARN   (1ull << 27)
#define DW1000_SYS_STATUS_TXBERR    (1ull << 28)
#define DW1000_SYS_STATUS_AFFREJ    (1ull << 29)
#define DW1000_SYS_STATUS_HSRBP     (1ull << 30)
#define DW1000_SYS_STATUS_ICRBP     (1ull << 31)
#define DW1000_SYS_STATUS_RXRSCS    (1ull << 32)
#define DW1000_SYS_STATUS_RXPREJ    (1ull << 33)
#define DW1000_SYS_STATUS_TXPUTE    (1ull << 34)

/** Bits a write can never change: IRQS mirrors the line, ICRBP/HSRBP are buffer pointers. */
#define DW1000_SYS_STATUS_RO_MASK \
	(DW1000_SYS_STATUS_IRQS | DW1000_SYS_STATUS_ICRBP | DW1000_SYS_STATUS_HSRBP)
/** Frame transmitted and its events. */
#define DW1000_SYS_STATUS_ALL_TX                                                       \
	(DW1000_SYS_STATUS_TXFRB | DW1000_SYS_STATUS_TXPRS | DW1000_SYS_STATUS_TXPHS | \
	 DW1000_SYS_STATUS_TXFRS)
/** Good reception and its events. */
#define DW1000_SYS_STATUS_ALL_RX_GOOD                                                     \
	(DW1000_SYS_STATUS_RXPRD | DW1000_SYS_STATUS_RXSFDD | DW1000_SYS_STATUS_LDEDONE | \
	 DW1000_SYS_STATUS_RXPHD | DW1000_SYS_STATUS_RXDFR | DW1000_SYS_STATUS_RXFCG)
/** Receive errors after which the receiver must be reset (PHE, FCE, RFSL, SFDTO, LDEERR). */
#define DW1000_SYS_STATUS_ALL_RX_ERR                                                    \
	(DW1000_SYS_STATUS_RXPHE | DW1000_SYS_STATUS_RXFCE | DW1000_SYS_STATUS_RXRFSL | \
	 DW1000_SYS_STATUS_RXSFDTO | DW1000_SYS_STATUS_AFFREJ | DW1000_SYS_STATUS_LDEERR)
/** Receive timeouts (frame wait, preamble detection). */
#define DW1000_SYS_STATUS_ALL_RX_TO (DW1000_SYS_STATUS_RXRFTO | DW1000_SYS_STATUS_RXPTO)

/* RX_FINFO (0x10) */
#define DW1000_RX_FINFO_RXFLEN_MASK  0x3FFu /* with the RXFLE extension bits */
#define DW1000_RX_FINFO_RXPACC_SHIFT 20

/* CHAN_CTRL (0x1F) */
#define DW1000_CHAN_CTRL_TX_CHAN_SHIFT  0
#define DW1000_CHAN_CTRL_RX_CHAN_SHIFT  4
#define DW1000_CHAN_CTRL_DWSFD          (1u << 17)
#define DW1000_CHAN_CTRL_RXPRF_SHIFT    18
#define DW1000_CHAN_CTRL_TNSSFD         (1u << 20)
#define DW1000_CHAN_CTRL_RNSSFD         (1u << 21)
#define DW1000_CHAN_CTRL_TX_PCODE_SHIFT 22
#define DW1000_CHAN_CTRL_RX_PCODE_SHIFT 27

/* RF_STATUS (0x28:2C) */
#define DW1000_RF_STATUS_CPLLLOCK (1u << 0)

/* OTP_CTRL (0x2D:06), OTP_SF (0x2D:12) */
#define DW1000_OTP_CTRL_OTPRDEN (1u << 0)
#define DW1000_OTP_CTRL_OTPREAD (1u << 1)
#define DW1000_OTP_CTRL_LDELOAD (1u << 15)
#define DW1000_OTP_SF_LDO_KICK  (1u << 1)

/* OTP memory map (User Manual §6.3.1) [32-bit word addresses] */
#define DW1000_OTP_LDOTUNE_LO 0x04u /* LDOTUNE_CAL bytes 0..3 */
#define DW1000_OTP_LDOTUNE_HI 0x05u /* LDOTUNE_CAL byte 4 */
#define DW1000_OTP_PART_ID    0x06u
#define DW1000_OTP_LOT_ID     0x07u
#define DW1000_OTP_XTAL_TRIM  0x1Eu /* [4:0] crystal trim, [15:8] OTP revision */
#define DW1000_OTP_WORDS      0x20u

/* FS_XTALT (0x2B:0E): bits 7:5 must be written 011 (User Manual §7.2.44.3) */
#define DW1000_FS_XTALT_RESERVED 0x60u
#define DW1000_FS_XTALT_MASK     0x1Fu
#define DW1000_FS_XTALT_MIDRANGE 0x10u

/* PMSC_CTRL0 (0x36:00) */
#define DW1000_PMSC_CTRL0_SYSCLKS_MASK    0x3u
#define DW1000_PMSC_CTRL0_SYSCLKS_AUTO    0x0u
#define DW1000_PMSC_CTRL0_SYSCLKS_XTI     0x1u
#define DW1000_PMSC_CTRL0_SYSCLKS_PLL     0x2u
/** Soft reset field, bits 31:28 (active low): all ones = run; RX reset = clear bit 28. */
#define DW1000_PMSC_CTRL0_SOFTRESET_SHIFT 28
#define DW1000_PMSC_CTRL0_SOFTRESET_MASK  (0xFu << 28)
#define DW1000_PMSC_CTRL0_SOFTRESET_RX    (0xEu << 28)

#ifdef __cplusplus
}
#endif
#endif /* DW1000_REGS_H */
