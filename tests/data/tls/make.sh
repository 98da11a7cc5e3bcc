#!/bin/sh
# Regenerates the TEST-ONLY certificates of this folder (see README.md). Needs the openssl CLI.
# The CA's private key lives only in a temporary folder and is deleted: nothing else can be signed with it.
set -eu
cd "$(dirname "$0")"
days=36500  # about 100 years: the tests must not start failing when a certificate expires
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

openssl req -x509 -new -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes -sha256 -days "$days" \
  -keyout "$tmp/ca.key" -out ca.pem -subj "/CN=av4ev test CA (not for use outside the tests)" \
  -addext "basicConstraints=critical,CA:TRUE" -addext "keyUsage=critical,keyCertSign,cRLSign" \
  -addext "subjectKeyIdentifier=hash"

leaf() {  # leaf NAME SAN
  openssl req -new -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes -sha256 \
    -keyout "$1.key" -out "$tmp/$1.csr" -subj "/CN=av4ev test caster $1"
  printf 'basicConstraints=critical,CA:FALSE\nkeyUsage=critical,digitalSignature\nextendedKeyUsage=serverAuth\nsubjectAltName=%s\nsubjectKeyIdentifier=hash\nauthorityKeyIdentifier=keyid\n' "$2" > "$tmp/$1.ext"
  openssl x509 -req -in "$tmp/$1.csr" -CA ca.pem -CAkey "$tmp/ca.key" -CAcreateserial -CAserial "$tmp/ca.srl" -days "$days" -sha256 \
    -extfile "$tmp/$1.ext" -out "$1.pem"
}
leaf server "IP:127.0.0.1,DNS:localhost"
leaf other-host "DNS:caster.invalid"

# expired: for 127.0.0.1 and localhost like server.pem, but valid only in 2020 (openssl ca sets the dates)
openssl req -new -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes -sha256 \
  -keyout expired.key -out "$tmp/expired.csr" -subj "/CN=av4ev test caster expired"
: > "$tmp/index.txt"
printf '[ca]\ndefault_ca=test\n[test]\ndatabase=%s/index.txt\nnew_certs_dir=%s\nserial=%s/ca.srl\ndefault_md=sha256\npolicy=any\nunique_subject=no\n[any]\ncommonName=supplied\n' \
  "$tmp" "$tmp" "$tmp" > "$tmp/ca.cnf"
openssl ca -batch -notext -config "$tmp/ca.cnf" -cert ca.pem -keyfile "$tmp/ca.key" -in "$tmp/expired.csr" \
  -startdate 20200101000000Z -enddate 20201231235959Z -extfile "$tmp/server.ext" -out expired.pem
