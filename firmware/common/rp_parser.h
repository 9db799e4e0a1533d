/* Streaming, resynchronising parser of serial-link frames (byte at a time). */
#ifndef RP_PARSER_H
#define RP_PARSER_H

#include <stdint.h>
#include "ragno_protocol.h"

/*
 * Usage: after every rp_parser_push(), call rp_parser_next() until it returns
 * NULL. Each non-NULL result points at one complete frame (SYNC0 first, CRC
 * checked, TYPE declared, LEN right), rp_frame_size() bytes long, valid until
 * the next push/next call. On any error only the first sync byte is dropped
 * and the buffer is rescanned from the byte after it, so a frame hidden behind
 * a truncated or corrupt one is still found. Field values are not checked
 * here: the receiver validates them (the master NAKs bad orders).
 * Same algorithm and counters as ragno.link.protocol.FrameParser.
 */
typedef struct {
	uint8_t buf[RP_MAX_FRAME];
	uint8_t n;		/* bytes buffered */
	uint8_t consume;	/* size of the frame handed out last */
	uint8_t crc_n;		/* bytes from TYPE on already in crc */
	uint16_t crc;		/* running CRC of the candidate so far */
	uint32_t frames_ok;	/* frames handed out */
	uint32_t crc_errors;	/* complete candidates with a bad CRC */
	uint32_t garbage_bytes;	/* bytes dropped while hunting for a frame */
	uint32_t length_errors;	/* declared TYPE, wrong LEN */
	uint32_t type_errors;	/* SYNC0 SYNC1 then an undeclared TYPE */
} rp_parser_t;

void rp_parser_init(rp_parser_t *p);
void rp_parser_push(rp_parser_t *p, uint8_t byte);
const uint8_t *rp_parser_next(rp_parser_t *p);

/* Total size of a frame whose LEN byte is valid. */
static inline uint8_t rp_frame_size(const uint8_t *frame)
{
	return (uint8_t)(frame[RP_OFF_LEN] + RP_OVERHEAD);
}

/*
 * Completes a frame whose payload is already at frame + RP_OFF_PAYLOAD:
 * writes sync, TYPE, LEN (from the type), SEQ and CRC. Returns the frame
 * size, or 0 for an undeclared type.
 */
uint8_t rp_frame_seal(uint8_t *frame, uint8_t type, uint8_t seq);

#endif
