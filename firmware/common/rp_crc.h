/* CRCs of the two links: CRC-16/CCITT-FALSE (serial) and CRC-8 (leg SPI). */
#ifndef RP_CRC_H
#define RP_CRC_H

#include <stdint.h>

#define RP_CRC16_INIT 0xFFFFu

/* CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, MSB first, no xorout. */
uint16_t rp_crc16_update(uint16_t crc, uint8_t byte);
uint16_t rp_crc16(const uint8_t *p, uint16_t n);

/* CRC-8/I-432-1 (ATM HEC): poly 0x07, init 0x00, xorout 0x55. The xorout
 * makes an all-zero transfer (a dead or unselected bus) fail the check. */
uint8_t rp_crc8(const uint8_t *p, uint8_t n);

#endif
