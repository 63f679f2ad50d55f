/* SPDX-License-Identifier: BSD-3-Clause */
/**
 * @file ls_crc.h
 * @brief The two CRCs of the Lodestone stream framing (proto/PROTOCOL.md).
 *
 * Parameters follow the RevEng CRC catalogue (reveng.sourceforge.io/crc-catalogue):
 * - CRC-16/IBM-3740 (a.k.a. CRC-16/CCITT-FALSE): poly 0x1021, init 0xFFFF, no reflection,
 *   xorout 0, check("123456789") = 0x29B1. Protects the frame header.
 * - CRC-32/ISCSI (CRC-32C, Castagnoli): poly 0x1EDC6F41 (reflected 0x82F63B78), init and xorout
 *   0xFFFFFFFF, reflected in and out, check("123456789") = 0xE3069283. Protects the payload:
 *   Hamming distance 6 up to 5,243 data bits (655 bytes) and 4 beyond, so every 1-, 2- and
 *   3-bit error in any frame is caught (Koopman, "32-Bit Cyclic Redundancy Codes for Internet
 *   Applications", DSN 2002).
 *
 * Pure functions, no state, table-driven (tables in .rodata).
 */
#ifndef LS_CRC_H
#define LS_CRC_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/** @brief CRC-16/IBM-3740 of @p len bytes at @p data. */
uint16_t ls_crc16(const uint8_t *data, size_t len);

/**
 * @brief Continue a CRC-32C over more data.
 * @param crc value returned by a previous call, or 0 to start
 * @return the CRC-32C of everything fed so far
 */
uint32_t ls_crc32c_update(uint32_t crc, const uint8_t *data, size_t len);

/** @brief CRC-32C of @p len bytes at @p data. */
static inline uint32_t ls_crc32c(const uint8_t *data, size_t len)
{
	return ls_crc32c_update(0, data, len);
}

#ifdef __cplusplus
}
#endif
#endif /* LS_CRC_H */
