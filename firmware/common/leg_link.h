/* The master <-> leg SPI transfer: 6 bytes each way, full duplex, CRC-8. */
#ifndef LEG_LINK_H
#define LEG_LINK_H

#include <stdint.h>

/*
 * One transfer = one chip-select window of LL_SIZE bytes. While the master
 * shifts its command out, the leg shifts its reply (prepared after the
 * previous transfer) back in the same clocks, as in the paper.
 *
 * master -> leg:                         leg -> master:
 *  0  cmd[3:0] | ref0[11:8] << 4          0  status (LL_ST_*), bits 5-7 zero
 *  1  ref0[7:0]                           1  pot0[7:0]
 *  2  ref1[7:0]                           2  pot1[7:0]
 *  3  ref2[7:0]                           3  pot2[7:0]
 *  4  ref1[11:8] | ref2[11:8] << 4        4  pot0[9:8] | pot1[9:8] << 2 |
 *                                            pot2[9:8] << 4, bits 6-7 zero
 *  5  CRC-8/I-432-1 of bytes 0-4          5  CRC-8/I-432-1 of bytes 0-4
 *
 * cmd: bits 0-1 reflex mode (RP_REFLEX_MODE_*, 3 is invalid), bit 2 hold,
 * bit 3 relax. References are pulse widths in us (12 bits). A transfer with
 * a bad CRC, an invalid mode or reserved bits set is dropped whole.
 */
#define LL_SIZE 6u
#define LL_PAYLOAD 5u

#define LL_CMD_MODE_MASK 0x03u
#define LL_CMD_HOLD 0x04u
#define LL_CMD_RELAX 0x08u

#define LL_ST_FOOT 0x01u	/* foot switch closed (debounced) */
#define LL_ST_BLOCKED 0x02u	/* blocked by the reflex */
#define LL_ST_RELAXED 0x04u	/* no servo pulses */
#define LL_ST_RX_ERROR 0x08u	/* a transfer was dropped since last reply */
#define LL_ST_NO_REFS 0x10u	/* no references since reset */
#define LL_ST_MASK 0x1Fu

/* Time the master leaves after each byte so the leg's SPI interrupt can
 * load the next reply byte (see docs/firmware.md for the budget). */
#define LL_GAP_US 10u
/* Time from a chip select going low to its first clock. */
#define LL_SELECT_US 2u

typedef struct {
	uint8_t mode;
	uint8_t hold;
	uint8_t relax;
	uint16_t ref[3];
} ll_cmd_t;

typedef struct {
	uint8_t status;
	uint16_t pot[3];
} ll_reply_t;

void ll_pack_cmd(const ll_cmd_t *c, uint8_t out[LL_SIZE]);
/* ll_pack_cmd in two halves (bytes 0-4, then the CRC), so the master can
 * spread the work over the gaps between SPI bytes. */
void ll_fill_cmd(const ll_cmd_t *c, uint8_t out[LL_SIZE]);
static inline void ll_seal(uint8_t out[LL_SIZE]);
/* Returns 1 and fills c when the transfer is valid, else 0. */
uint8_t ll_unpack_cmd(const uint8_t in[LL_SIZE], ll_cmd_t *c);
void ll_pack_reply(const ll_reply_t *r, uint8_t out[LL_SIZE]);
uint8_t ll_unpack_reply(const uint8_t in[LL_SIZE], ll_reply_t *r);
/* ll_unpack_reply in two halves: the checks, then the fields. */
uint8_t ll_check_reply(const uint8_t in[LL_SIZE]);
void ll_read_reply(const uint8_t in[LL_SIZE], ll_reply_t *r);

uint8_t rp_crc8(const uint8_t *p, uint8_t n);

static inline void ll_seal(uint8_t out[LL_SIZE])
{
	out[LL_PAYLOAD] = rp_crc8(out, LL_PAYLOAD);
}

/* Slave side byte engine, run from the leg's SPI interrupt. The reply is
 * double-buffered: the interrupt shifts out tx[cur] while the main loop
 * writes the other buffer, and the two are swapped (one byte store) only
 * between select windows, so no long critical section is ever needed. */
typedef struct {
	uint8_t rx[LL_SIZE];
	uint8_t tx[2][LL_SIZE];
	volatile uint8_t cur;	/* tx buffer being shifted out */
	volatile uint8_t idx;	/* bytes received in this select window */
} ll_slave_t;

/* The reply buffer the next select window will shift out. */
static inline uint8_t *ll_slave_tx(ll_slave_t *s)
{
	return s->tx[s->cur];
}

/* Stores the byte just received, returns the byte to load into SPDR for
 * the next one. A window longer than LL_SIZE marks idx LL_SIZE + 1 so the
 * whole transfer is dropped, not mistaken for a good one. */
static inline uint8_t ll_slave_byte(ll_slave_t *s, uint8_t in)
{
	uint8_t i = s->idx;

	if (i < LL_SIZE) {
		s->rx[i] = in;
		s->idx = ++i;
		return i < LL_SIZE ? s->tx[s->cur][i] : 0xFF;
	}
	s->idx = LL_SIZE + 1;
	return 0xFF;
}

#endif
