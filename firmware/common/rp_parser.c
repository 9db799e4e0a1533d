/* Serial-link frame parser and frame sealing; see rp_parser.h for the rules. */
#include <string.h>
#include "rp_parser.h"
#include "rp_crc.h"

void rp_parser_init(rp_parser_t *p)
{
	memset(p, 0, sizeof(*p));
	p->crc = RP_CRC16_INIT;
}

static void drop(rp_parser_t *p, uint8_t k)
{
	memmove(p->buf, p->buf + k, (size_t)(p->n - k));
	p->n = (uint8_t)(p->n - k);
	/* a new candidate starts: its CRC is built up again */
	p->crc_n = 0;
	p->crc = RP_CRC16_INIT;
}

/* A candidate starting with SYNC0 failed: drop that one byte only. */
static void reject(rp_parser_t *p, uint32_t *counter)
{
	if (counter)
		(*counter)++;
	p->garbage_bytes++;
	drop(p, 1);
}

void rp_parser_push(rp_parser_t *p, uint8_t byte)
{
	if (p->consume) {
		drop(p, p->consume);
		p->consume = 0;
	}
	/* Only reachable when the caller skipped rp_parser_next(): a full
	 * buffer is always decided there. Keep the newest bytes. */
	if (p->n >= sizeof(p->buf))
		reject(p, 0);
	p->buf[p->n++] = byte;
}

const uint8_t *rp_parser_next(rp_parser_t *p)
{
	uint8_t *b = p->buf;

	if (p->consume) {
		drop(p, p->consume);
		p->consume = 0;
	}
	while (p->n) {
		int16_t len;
		uint8_t size, k;

		if (b[0] != RP_SYNC0) {
			for (k = 1; k < p->n && b[k] != RP_SYNC0; k++)
				;
			p->garbage_bytes += k;
			drop(p, k);
			continue;
		}
		if (p->n < 2)
			return 0;
		if (b[1] != RP_SYNC1) {
			reject(p, 0);
			continue;
		}
		if (p->n < 3)
			return 0;
		len = rp_payload_len(b[RP_OFF_TYPE]);
		if (len < 0) {
			reject(p, &p->type_errors);
			continue;
		}
		if (p->n < 4)
			return 0;
		if (b[RP_OFF_LEN] != (uint8_t)len) {
			reject(p, &p->length_errors);
			continue;
		}
		size = (uint8_t)(len + RP_OVERHEAD);
		/* CRC the candidate as its bytes arrive, so a completed
		 * frame is checked at once (the serial link leaves ~1400
		 * idle cycles per byte, the end of a frame does not). */
		for (k = (uint8_t)(RP_OFF_TYPE + p->crc_n);
		     k < p->n && k < size - RP_CRC_SIZE; k++, p->crc_n++)
			p->crc = rp_crc16_update(p->crc, b[k]);
		if (p->n < size)
			return 0;
		if (p->crc != rp_get_u16(b + size - RP_CRC_SIZE)) {
			reject(p, &p->crc_errors);
			continue;
		}
		p->frames_ok++;
		p->consume = size;
		return b;
	}
	return 0;
}

uint8_t rp_frame_seal(uint8_t *frame, uint8_t type, uint8_t seq)
{
	int16_t len = rp_payload_len(type);
	uint8_t size;

	if (len < 0)
		return 0;
	size = (uint8_t)(len + RP_OVERHEAD);
	frame[0] = RP_SYNC0;
	frame[1] = RP_SYNC1;
	frame[RP_OFF_TYPE] = type;
	frame[RP_OFF_LEN] = (uint8_t)len;
	frame[RP_OFF_SEQ] = seq;
	rp_put_u16(frame + size - RP_CRC_SIZE,
		   rp_crc16(frame + RP_OFF_TYPE, (uint16_t)(size - 4)));
	return size;
}
